"""Visual vocabularies and nearest-word quantisation (docs/algorithms.md section 7).

Binary descriptors (ORB, 32 bytes) are compared by Hamming distance, float descriptors by
L2. Quantisation runs in C (``smc_ros.perception._bow``: hardware popcount, GIL released)
with a numpy reference for every function that the tests hold it equal to. For large
vocabularies an inverted-file index (a two-level vocabulary tree: coarse centres over the
words, each with its word list) searches only the lists of the ``nprobe`` nearest
centres; its agreement with brute force is measured, not assumed (``bench/run.py``).

Training: k-majority (binary k-means: each centre is the bitwise majority of its members),
k-means (float), and OpenFABMAP's modified sequential clustering (float; Teynor &
Burkhardt 2007). Vocabularies are saved as ``.npz`` without pickle.
"""

from dataclasses import dataclass
import math

import numpy as np

from . import _bow

_POPCOUNT = np.array([bin(i).count('1') for i in range(256)], np.uint8)


def _u8(a, name, ndim=2):
    a = np.asarray(a)
    if a.dtype != np.uint8 or a.ndim != ndim:
        raise ValueError(f'{name} must be a {ndim}-D uint8 array, got {a.dtype} {a.shape}')
    return np.ascontiguousarray(a)


def _f32(a, name):
    a = np.asarray(a)
    if a.ndim != 2 or not np.issubdtype(a.dtype, np.floating):
        raise ValueError(f'{name} must be a 2-D float array, got {a.dtype} {a.shape}')
    if not np.isfinite(a).all():
        raise ValueError(f'{name} has NaN or infinite values')
    return np.ascontiguousarray(a, dtype=np.float32)


# --- brute-force nearest word: numpy references -----------------------------------------

def hamming_distances_numpy(desc, words) -> np.ndarray:
    """All N x V Hamming distances (numpy reference)."""
    x = np.bitwise_xor(desc[:, None, :], words[None, :, :])
    return _POPCOUNT[x].sum(axis=2, dtype=np.int32)


def hamming_nearest_numpy(desc, words):
    """(index, distance) of each descriptor's nearest word; ties go to the lower index."""
    desc, words = _u8(desc, 'descriptors'), _u8(words, 'words')
    out_i = np.empty(len(desc), np.int32)
    out_d = np.empty(len(desc), np.int32)
    for start in range(0, len(desc), 64):                 # bounded memory
        d = hamming_distances_numpy(desc[start:start + 64], words)
        out_i[start:start + 64] = d.argmin(axis=1)
        out_d[start:start + 64] = d.min(axis=1)
    return out_i, out_d


def l2_nearest_numpy(desc, words):
    desc, words = _f32(desc, 'descriptors'), _f32(words, 'words')
    d2 = ((desc.astype(np.float64)[:, None, :] - words.astype(np.float64)[None]) ** 2).sum(2)
    i = d2.argmin(axis=1).astype(np.int32)
    return i, np.sqrt(d2[np.arange(len(desc)), i]).astype(np.float32)


# --- the C versions ---------------------------------------------------------------------

def _nearest(c_function, desc, words, dist_dtype):
    if desc.shape[1] != words.shape[1] or len(words) == 0:
        raise ValueError(f'descriptors have {desc.shape[1]} elements, words '
                         f'{words.shape[1]} ({len(words)} words)')
    idx = np.empty(len(desc), np.int32)
    dist = np.empty(len(desc), dist_dtype)
    c_function(desc, words, desc.shape[1], idx, dist)
    return idx, dist


def hamming_nearest(desc, words):
    """(index, distance) of each binary descriptor's nearest word, brute force in C."""
    return _nearest(_bow.hamming_nearest, _u8(desc, 'descriptors'), _u8(words, 'words'),
                    np.int32)


def l2_nearest(desc, words):
    """(index, distance) of each float descriptor's nearest word, brute force in C."""
    return _nearest(_bow.l2_nearest, _f32(desc, 'descriptors'), _f32(words, 'words'),
                    np.float32)


# --- training ---------------------------------------------------------------------------

def majority(bits_sum, count, nbytes):
    """Bitwise majority of ``count`` descriptors whose unpacked bit sums are ``bits_sum``."""
    return np.packbits(bits_sum * 2 > count, axis=-1)[..., :nbytes]


def k_majority(desc, k, iterations=10, seed=0):
    """Binary k-means (k-majority): centres are the bitwise majority of their members."""
    desc = _u8(desc, 'descriptors')
    if not (1 <= k <= len(desc)):
        raise ValueError(f'need 1 <= k <= {len(desc)} descriptors, got k={k}')
    rng = np.random.default_rng(seed)
    centres = desc[rng.choice(len(desc), k, replace=False)].copy()
    bits = np.unpackbits(desc, axis=1).astype(np.int32)
    for _ in range(iterations):
        assign, _ = hamming_nearest(desc, centres)
        sums = np.zeros((k, bits.shape[1]), np.int64)
        np.add.at(sums, assign, bits)
        counts = np.bincount(assign, minlength=k)
        new = majority(sums, counts[:, None], desc.shape[1])
        empty = counts == 0
        new[empty] = desc[rng.choice(len(desc), int(empty.sum()))]
        if np.array_equal(new, centres):
            break
        centres = new
    return centres


def kmeans(desc, k, iterations=20, seed=0):
    desc = _f32(desc, 'descriptors')
    if not (1 <= k <= len(desc)):
        raise ValueError(f'need 1 <= k <= {len(desc)} descriptors, got k={k}')
    rng = np.random.default_rng(seed)
    centres = [desc[rng.integers(len(desc))]]            # k-means++ seeding
    d2 = ((desc - centres[0]) ** 2).sum(1)
    for _ in range(k - 1):
        p = d2 / d2.sum() if d2.sum() > 0 else None
        centres.append(desc[rng.choice(len(desc), p=p)])
        d2 = np.minimum(d2, ((desc - centres[-1]) ** 2).sum(1))
    centres = np.asarray(centres, np.float32)
    for _ in range(iterations):
        assign, _ = l2_nearest(desc, centres)
        sums = np.zeros_like(centres, dtype=np.float64)
        np.add.at(sums, assign, desc)
        counts = np.bincount(assign, minlength=k)
        new = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], centres)
        new = new.astype(np.float32)
        if np.allclose(new, centres):
            break
        centres = new
    return centres


def modified_sequential_clustering(desc, cluster_size):
    """OpenFABMAP's BOWMSCTrainer: (1) a descriptor farther than ``cluster_size`` from every
    centre so far becomes a centre, in order; (2) assign all to the nearest centre; (3) each
    word is the mean of its members."""
    desc = _f32(desc, 'descriptors')
    if not (cluster_size > 0 and math.isfinite(cluster_size)):
        raise ValueError(f'cluster_size must be positive, got {cluster_size}')
    centres = [desc[0]]
    for d in desc[1:]:
        c = np.asarray(centres)
        if np.sqrt(((c - d) ** 2).sum(1)).min() > cluster_size:
            centres.append(d)
    centres = np.asarray(centres, np.float32)
    assign, _ = l2_nearest(desc, centres)
    sums = np.zeros(centres.shape, np.float64)
    np.add.at(sums, assign, desc)
    return (sums / np.bincount(assign, minlength=len(centres))[:, None]).astype(np.float32)


# --- the inverted-file index (a two-level vocabulary tree) ------------------------------

@dataclass
class HammingIndex:
    """Coarse centres over the words, and for each the ids of the words nearest to it."""

    words: np.ndarray
    coarse: np.ndarray
    offsets: np.ndarray
    members: np.ndarray
    nprobe: int = 4

    @classmethod
    def build(cls, words, n_coarse=None, nprobe=4, seed=0, lists_per_word=3):
        """Coarse centres by k-majority over the words (4 sqrt(V) of them by default); each
        word joins the lists of its ``lists_per_word`` nearest centres (more than one
        raises the chance that a descriptor's nearest word is in a probed list)."""
        words = _u8(words, 'words')
        n_coarse = n_coarse or max(1, min(len(words), int(round(4 * math.sqrt(len(words))))))
        lists_per_word = min(lists_per_word, n_coarse)
        if not 1 <= lists_per_word <= n_coarse:
            raise ValueError(f'lists_per_word must be in 1..{n_coarse}, got {lists_per_word}')
        coarse = k_majority(words, n_coarse, iterations=8, seed=seed)
        if lists_per_word == 1:
            assign = hamming_nearest(words, coarse)[0][:, None]
        else:
            assign = np.empty((len(words), lists_per_word), np.int64)
            for start in range(0, len(words), 512):
                d = hamming_distances_numpy(words[start:start + 512], coarse)
                assign[start:start + 512] = np.argsort(d, axis=1, kind='stable')[
                    :, :lists_per_word]
        flat = assign.ravel()
        word_of = np.repeat(np.arange(len(words), dtype=np.int32), assign.shape[1])
        order = np.argsort(flat, kind='stable')
        offsets = np.zeros(n_coarse + 1, np.int32)
        offsets[1:] = np.cumsum(np.bincount(flat, minlength=n_coarse))
        return cls(words, coarse, offsets, word_of[order].astype(np.int32), nprobe)

    def nearest(self, desc):
        desc = _u8(desc, 'descriptors')
        if desc.shape[1] != self.words.shape[1]:
            raise ValueError(f'descriptors have {desc.shape[1]} B, words {self.words.shape[1]}')
        idx = np.empty(len(desc), np.int32)
        dist = np.empty(len(desc), np.int32)
        _bow.hamming_nearest_ivf(desc, self.coarse, self.offsets, self.members, self.words,
                                 desc.shape[1], self.nprobe, idx, dist)
        miss = idx < 0                    # every probed list empty: search all the words
        if miss.any():
            idx[miss], dist[miss] = hamming_nearest(desc[miss], self.words)
        return idx, dist

    def nearest_numpy(self, desc):
        """Numpy reference of :meth:`nearest` (same probes, same tie rule)."""
        desc = _u8(desc, 'descriptors')
        dc = hamming_distances_numpy(desc, self.coarse)
        out_i = np.empty(len(desc), np.int32)
        out_d = np.empty(len(desc), np.int32)
        for i in range(len(desc)):
            probes = np.argsort(dc[i], kind='stable')[:self.nprobe]
            cand = np.concatenate([self.members[self.offsets[p]:self.offsets[p + 1]]
                                   for p in probes])
            if len(cand) == 0:            # as the C path: all the words
                cand = np.arange(len(self.words))
            d = hamming_distances_numpy(desc[i:i + 1], self.words[cand])[0]
            best = d.min()
            out_i[i] = cand[d == best].min()
            out_d[i] = best
        return out_i, out_d


# --- storage ----------------------------------------------------------------------------

def save_vocabulary(path, words, **arrays):
    """Write the words (and any extra arrays, e.g. a Chow-Liu tree) to ``path`` (.npz)."""
    np.savez(path, words=np.asarray(words), **{k: np.asarray(v) for k, v in arrays.items()})


def load_vocabulary(path) -> dict:
    """The arrays of a vocabulary file; never unpickles."""
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f'{path} is not a vocabulary file: {exc}') from None
    if 'words' not in data:
        raise ValueError(f'{path} has no "words" array')
    return data
