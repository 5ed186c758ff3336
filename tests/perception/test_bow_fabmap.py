"""The C bag-of-words matcher and FAB-MAP against their numpy references and by hand."""

import itertools
import math

from conftest import REPO
import numpy as np
import pytest

from smc_ros.perception import _bow
from smc_ros.perception import bag_of_words as bow
from smc_ros.perception import fabmap as fm


@pytest.mark.parametrize('seed', range(5))
def test_hamming_nearest_c_equals_numpy(seed):
    rng = np.random.default_rng(seed)
    nbytes = [32, 8, 13, 1, 61][seed]
    words = rng.integers(0, 256, (rng.integers(1, 400), nbytes), dtype=np.uint8)
    desc = rng.integers(0, 256, (rng.integers(1, 120), nbytes), dtype=np.uint8)
    desc[:5 if len(desc) > 5 else 0] = words[:5 if len(desc) > 5 else 0] if len(words) >= 5 \
        else desc[:0]
    ci, cd = bow.hamming_nearest(desc, words)
    ni, nd = bow.hamming_nearest_numpy(desc, words)
    assert np.array_equal(ci, ni) and np.array_equal(cd, nd)


def test_l2_nearest_c_equals_numpy():
    rng = np.random.default_rng(3)
    words = rng.normal(size=(300, 64)).astype(np.float32)
    desc = rng.normal(size=(50, 64)).astype(np.float32)
    ci, cd = bow.l2_nearest(desc, words)
    ni, nd = bow.l2_nearest_numpy(desc, words)
    assert np.array_equal(ci, ni)
    np.testing.assert_allclose(cd, nd, rtol=1e-5)


def clustered(rng, n_centres, per, nbytes=32, flips=20):
    centres = rng.integers(0, 256, (n_centres, nbytes), dtype=np.uint8)
    bits = np.unpackbits(np.repeat(centres, per, axis=0), axis=1)
    noise = np.zeros_like(bits)
    for row in noise:
        row[rng.choice(bits.shape[1], flips, replace=False)] = 1
    return np.packbits(bits ^ noise, axis=1)


@pytest.mark.parametrize('lists_per_word', [1, 3])
def test_inverted_file_index_c_equals_numpy_and_converges_to_brute_force(lists_per_word):
    rng = np.random.default_rng(0)
    words = bow.k_majority(clustered(rng, 200, 10), 1000, iterations=3)
    desc = clustered(rng, 200, 1, flips=24)
    bi, bd = bow.hamming_nearest(desc, words)
    agreement = []
    for nprobe in (2, 8, 40):
        index = bow.HammingIndex.build(words, n_coarse=40, nprobe=nprobe,
                                       lists_per_word=lists_per_word)
        ci, cd = index.nearest(desc)
        ni, nd = index.nearest_numpy(desc)
        assert np.array_equal(ci, ni) and np.array_equal(cd, nd)
        assert (cd >= bd).all()                   # never better than the exact answer
        agreement.append(np.mean(cd == bd))
    assert agreement[0] <= agreement[1] <= agreement[2] == 1.0   # all lists probed: exact
    assert np.array_equal(ci, bi)


def test_training_recovers_clusters():
    rng = np.random.default_rng(1)
    data = clustered(rng, 8, 50, flips=10)
    centres = bow.k_majority(data, 8, seed=2)
    assign, dist = bow.hamming_nearest(data, centres)
    assert np.mean(dist) < 16 and len(np.unique(assign)) >= 7
    pts = np.concatenate([rng.normal(c, 0.05, (40, 4)) for c in np.eye(4)]).astype(np.float32)
    words = bow.modified_sequential_clustering(pts, 0.5)
    assert len(words) == 4
    np.testing.assert_allclose(np.sort(words.max(axis=1)), 1.0, atol=0.05)
    km = bow.kmeans(pts, 4, seed=0)
    assert len(np.unique(bow.l2_nearest(pts, km)[0])) == 4


def test_vocabulary_files_round_trip_without_pickle(tmp_path):
    words = np.arange(64, dtype=np.uint8).reshape(2, 32)
    path = str(tmp_path / 'vocab.npz')
    bow.save_vocabulary(path, words, cl_parent=np.array([0, 0]))
    data = bow.load_vocabulary(path)
    assert np.array_equal(data['words'], words)
    (tmp_path / 'bad.npz').write_bytes(b'nonsense')
    with pytest.raises(ValueError, match='not a vocabulary file'):
        bow.load_vocabulary(str(tmp_path / 'bad.npz'))


def test_c_boundary_checks_types_and_sizes():
    words = np.zeros((4, 32), np.uint8)
    with pytest.raises(ValueError, match='uint8'):
        bow.hamming_nearest(np.zeros((2, 32), np.float32), words)
    with pytest.raises(TypeError, match='element format'):
        _bow.hamming_nearest(np.zeros(64, np.float32), words, 32, np.zeros(2, np.int32),
                             np.zeros(2, np.int32))
    with pytest.raises(ValueError, match='sizes disagree'):
        _bow.hamming_nearest(np.zeros(64, np.uint8), words, 32, np.zeros(3, np.int32),
                             np.zeros(2, np.int32))
    with pytest.raises(ValueError, match='nbytes must be positive'):
        _bow.hamming_nearest(np.zeros(64, np.uint8), words, 0, np.zeros(2, np.int32),
                             np.zeros(2, np.int32))
    fwords = np.zeros((4, 8), np.float32)
    with pytest.raises(TypeError, match='element format'):
        _bow.l2_nearest(np.zeros(16, np.float32), fwords, 8, np.zeros(2, np.int32),
                        np.zeros(2, np.int32))              # distances must be float32
    with pytest.raises(ValueError, match='sizes disagree'):
        _bow.l2_nearest(np.zeros(12, np.float32), fwords, 8, np.zeros(1, np.int32),
                        np.zeros(1, np.float32))            # 12 is not a whole row of 8
    with pytest.raises(ValueError, match='dim must be positive'):
        _bow.l2_nearest(np.zeros(16, np.float32), fwords, -1, np.zeros(2, np.int32),
                        np.zeros(2, np.float32))
    with pytest.raises(ValueError, match='member out of range'):
        _bow.hamming_nearest_ivf(np.zeros(32, np.uint8), words[:1], np.array([0, 1], np.int32),
                                 np.array([9], np.int32), words, 32, 1, np.zeros(1, np.int32),
                                 np.zeros(1, np.int32))
    with pytest.raises(ValueError, match='out of range'):
        _bow.fabmap_sparse(np.zeros(1), np.zeros(2), np.zeros(1, np.int32),
                           np.array([0, 1], np.int64), np.array([5], np.int32), np.empty(0),
                           np.full(2, 0.5), np.full(2, 0.5), np.empty(0), np.zeros(1))


# --- FAB-MAP -----------------------------------------------------------------------------

def sample_tree_data(rng, v, n, flip=0.1):
    """Binary data from a random tree: each word copies its parent, flipped with p=flip."""
    parent = np.array([0] + [int(rng.integers(0, q)) for q in range(1, v)])
    Z = np.zeros((n, v), bool)
    Z[:, 0] = rng.random(n) < 0.4
    for q in range(1, v):
        Z[:, q] = Z[:, parent[q]] ^ (rng.random(n) < flip)
    return Z, parent


def test_chow_liu_recovers_the_generating_tree():
    rng = np.random.default_rng(0)
    Z, parent = sample_tree_data(rng, 12, 4000)
    tree = fm.train_chow_liu(Z)
    edges = {frozenset((q, int(p))) for q, p in enumerate(tree.parent) if q != p}
    truth = {frozenset((q, int(p))) for q, p in enumerate(parent) if q != p}
    assert edges == truth and len(edges) == 11
    # the tables are the smoothed frequencies, 0.98 f + 0.01, each counted here by hand
    for q in range(12):
        p = int(tree.parent[q])
        assert tree.marginal[q] == pytest.approx(0.98 * Z[:, q].mean() + 0.01, abs=1e-12)
        if p == q:
            assert tree.cond1[q] == tree.cond0[q] == tree.marginal[q]
            continue
        on, off = Z[:, p], ~Z[:, p]
        assert tree.cond1[q] == pytest.approx(0.98 * Z[on, q].mean() + 0.01, abs=1e-12)
        assert tree.cond0[q] == pytest.approx(0.98 * Z[off, q].mean() + 0.01, abs=1e-12)
        # a word that copies its parent (flip 0.1) is far likelier on when the parent is
        assert tree.cond1[q] > 0.8 and tree.cond0[q] < 0.2


def test_mutual_information_matches_its_definition():
    rng = np.random.default_rng(1)
    Z = rng.random((300, 5)) < 0.3
    Z[:, 1] = Z[:, 0] ^ (rng.random(300) < 0.2)
    mi = fm.mutual_information(Z)
    np.testing.assert_allclose(mi, fm.mutual_information_numpy(Z), rtol=1e-5, atol=1e-7)
    a, b = Z[:, 0], Z[:, 1]
    ref = 0.0
    for i, j in itertools.product((0, 1), repeat=2):
        pij = np.mean((a == i) & (b == j))
        if pij:
            ref += pij * math.log(pij / (np.mean(a == i) * np.mean(b == j)))
    assert mi[0, 1] == pytest.approx(ref, rel=1e-5) and mi[1, 0] == pytest.approx(ref, rel=1e-5)


def tiny_tree():
    # 5 words: 0 is the root; 1, 2 hang from 0; 3 from 1; 4 from 3
    return fm.ChowLiuTree(parent=np.array([0, 0, 0, 1, 3]),
                          marginal=np.array([0.3, 0.4, 0.2, 0.5, 0.25]),
                          cond1=np.array([0.3, 0.8, 0.6, 0.7, 0.9]),
                          cond0=np.array([0.3, 0.2, 0.05, 0.3, 0.1]))


def test_tiny_case_by_brute_force_enumeration_over_the_generators():
    tree = tiny_tree()
    g = np.array([0.9, 0.2, 0.5, 0.05, 0.7])
    pzge, pzgne = 0.39, 0.02
    total = 0.0
    for z in itertools.product((0, 1), repeat=5):
        z = np.array(z, bool)
        t0, t1 = fm.query_terms(z, tree, pzge, pzgne)
        ll = fm.loglik_dense(t0, t1, g[None, :])[0]
        # brute force: sum over all 2^5 generator states e of p(e | L) p(Z | e)
        p = 0.0
        for e in itertools.product((0, 1), repeat=5):
            pe = np.prod([g[q] if e[q] else 1 - g[q] for q in range(5)])
            pz = 1.0
            for q in range(5):
                # p(z_q = s | e_q, z_p) ∝ p(s | e_q) p(s | z_p) / p(s): the detector and
                # the tree combined by Bayes' rule (Cummins & Newman 2008, eq. 9),
                # normalised over both values of s, each factor read from its table
                zp = z[tree.parent[q]]

                def joint(s):
                    det = (pzge if e[q] else pzgne) if s else \
                        (1 - pzge if e[q] else 1 - pzgne)
                    given_parent = (tree.cond1[q] if zp else tree.cond0[q])
                    given_parent = given_parent if s else 1 - given_parent
                    prior = tree.marginal[q] if s else 1 - tree.marginal[q]
                    return det * given_parent / prior

                pz *= joint(z[q]) / (joint(True) + joint(False))
            p += pe * pz
        assert ll == pytest.approx(math.log(p), rel=1e-12)
        total += p
    assert total == pytest.approx(1.0, rel=1e-12)       # p(Z|L) is a distribution over Z


@pytest.mark.parametrize('density', [0.05, 0.2])
def test_dense_sparse_and_numpy_likelihoods_agree(density):
    rng = np.random.default_rng(7)
    v, m = 400, 60
    Z, _ = sample_tree_data(rng, v, 500, flip=0.3)
    Z &= rng.random(Z.shape) < density * 2.5
    tree = fm.train_chow_liu(Z)
    places = fm.SparsePlaces.from_observations(rng.random((m, v)) < density, tree)
    z = rng.random(v) < density
    t0, t1 = fm.query_terms(z, tree)
    G = places.dense()
    ref = fm.loglik_dense_numpy(t0, t1, G)
    np.testing.assert_allclose(fm.loglik_dense(t0, t1, G), ref, rtol=1e-9)
    np.testing.assert_allclose(fm.loglik_sparse(t0, t1, places), ref, rtol=1e-9)
    np.testing.assert_allclose(fm.loglik_sparse_numpy(t0, t1, places), ref, rtol=1e-9)
    inv = fm.InvertedPlaces(places, tree)
    np.testing.assert_allclose(inv.loglik(z), ref, rtol=1e-9)
    np.testing.assert_allclose(inv.loglik_words(np.flatnonzero(z)), ref, rtol=1e-9)
    np.testing.assert_allclose(inv.loglik(z, t0, t1), ref, rtol=1e-9)
    np.testing.assert_array_equal(inv.affected_words(np.flatnonzero(z)), inv.affected(z))
    # states seen several times: continuous generators by the recursive update
    counts = rng.integers(1, 5, m)
    Gc = np.empty((m, v))
    for i, k in enumerate(counts):
        g = tree.marginal.copy()
        for _ in range(k):
            g = fm.update_generator(g, rng.random(v) < density)
        Gc[i] = g
    cont = fm.SparsePlaces.from_generators(Gc, counts, tree)
    assert len(cont.words) < 0.6 * m * v
    ref = fm.loglik_dense_numpy(t0, t1, Gc)
    np.testing.assert_allclose(fm.loglik_sparse(t0, t1, cont), ref, rtol=1e-9)
    np.testing.assert_allclose(fm.loglik_sparse_numpy(t0, t1, cont), ref, rtol=1e-9)


def test_many_observation_places_that_never_differ_from_their_default_row():
    # e.g. states whose every observation was empty: no listed word at all
    rng = np.random.default_rng(3)
    Z, _ = sample_tree_data(rng, 40, 200, flip=0.3)
    tree = fm.train_chow_liu(Z)
    counts = np.array([1, 2, 3])
    G = fm.absent_generators(tree, 3)[counts]
    places = fm.SparsePlaces.from_generators(G, counts, tree)
    assert len(places.words) == 0 and places.continuous
    np.testing.assert_allclose(places.dense(), G)
    t0, t1 = fm.query_terms(Z[0], tree)
    ref = fm.loglik_dense_numpy(t0, t1, G)
    np.testing.assert_allclose(fm.loglik_sparse(t0, t1, places), ref, rtol=1e-12)
    np.testing.assert_allclose(fm.loglik_sparse_numpy(t0, t1, places), ref, rtol=1e-12)


def test_the_right_place_wins_and_a_new_scene_is_new():
    rng = np.random.default_rng(11)
    v = 300
    Z, _ = sample_tree_data(rng, v, 400, flip=0.35)
    Z &= rng.random(Z.shape) < 0.25
    tree = fm.train_chow_liu(Z)
    places_z = rng.random((20, v)) < 0.08
    places = fm.SparsePlaces.from_observations(places_z, tree)
    training = fm.SparsePlaces.from_observations(Z, tree)
    revisit = places_z[7] & (rng.random(v) < 0.8)          # place 7 again, some words missed
    t0, t1 = fm.query_terms(revisit, tree)
    post = fm.posterior(fm.loglik_sparse(t0, t1, places), fm.new_place_sampled(t0, t1, training))
    assert int(np.argmax(post)) == 8 and post.sum() == pytest.approx(1.0)
    novel = rng.random(v) < 0.08
    t0, t1 = fm.query_terms(novel, tree)
    post = fm.posterior(fm.loglik_sparse(t0, t1, places), fm.new_place_mean_field(t0, t1, tree))
    assert int(np.argmax(post)) == 0


@pytest.mark.parametrize('source', ['perception/_bow.c', 'models/_planner.c'])
def test_c_sources_compile_with_warnings_as_errors(tmp_path, source):
    import os
    import shutil
    import subprocess
    import sysconfig
    cc = shutil.which('gcc') or shutil.which('cc')
    if cc is None:
        pytest.skip('no C compiler')
    out = subprocess.run([cc, '-O2', '-Wall', '-Wextra', '-Werror', '-std=c11', '-fPIC',
                          '-c', os.path.join(REPO, 'smc_ros', source),
                          '-I', sysconfig.get_paths()['include'],
                          '-I', os.path.join(REPO, 'smc_ros'),
                          '-o', str(tmp_path / 'x.o')], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_c_boundary_refuses_foreign_byte_order_and_overflowing_sizes():
    words = np.zeros((2, 8), np.float32)
    out_i, out_d = np.zeros(1, np.int32), np.zeros(1, np.float32)
    # a big-endian float32 has the right size and the right last letter: still refused
    with pytest.raises(TypeError, match="format '>f'"):
        _bow.l2_nearest(np.zeros(8, '>f4'), words, 8, out_i, out_d)
    with pytest.raises(TypeError, match='format'):
        _bow.fabmap_dense(np.zeros(4, '>f8'), np.zeros(4), np.zeros(8), np.zeros(2))
    # a width whose row size wraps Py_ssize_t is a clear error, not a crash
    with pytest.raises(ValueError, match='overflows'):
        _bow.l2_nearest(np.zeros(8, np.float32), words, 2 ** 62, out_i, out_d)
    # little-endian spelled out is this machine's order (x86, ARM): accepted
    _bow.l2_nearest(np.zeros(8, '<f4'), words, 8, out_i, out_d)
    assert out_i[0] == 0


def test_an_index_whose_probed_lists_are_empty_still_finds_the_nearest_word():
    rng = np.random.default_rng(2)
    words = rng.integers(0, 256, (50, 32), dtype=np.uint8)
    coarse = np.vstack([words[:1], np.zeros((1, 32), np.uint8)])
    # centre 1 has an empty list; a query equal to it probes only that list
    index = bow.HammingIndex(words, coarse, np.array([0, 50, 50], np.int32),
                             np.arange(50, dtype=np.int32), nprobe=1)
    q = np.zeros((1, 32), np.uint8)
    exact = bow.hamming_nearest(q, words)
    for got in (index.nearest(q), index.nearest_numpy(q)):
        assert got[0][0] == exact[0][0] >= 0 and got[1][0] == exact[1][0]


def test_the_inverted_index_is_checked_only_where_a_query_reads():
    rng = np.random.default_rng(8)
    Z, _ = sample_tree_data(rng, 60, 200, flip=0.3)
    tree = fm.train_chow_liu(Z)
    inv = fm.InvertedPlaces(fm.SparsePlaces.from_observations(Z[:30], tree), tree)
    with pytest.raises(ValueError, match='outside the vocabulary'):
        inv.loglik_words([60])
    pool = inv._bin
    args = (pool.head, pool.blk_start.view, pool.blk_fill.view, pool.blk_next.view)
    empty = np.empty(0)

    def run(words, place, head=pool.head, nxt=pool.blk_next.view):
        _bow.fabmap_postings(np.zeros(30), np.asarray(words, np.int32), np.ones(len(words)),
                             empty, head, args[1], args[2], nxt, place, empty, empty, empty)
    used = np.flatnonzero(pool.length)
    q, other = int(used[0]), int(used[-1])
    # a corrupt list is found when a query reads it, not by a pass over the whole index
    places = np.array(pool.place.view)
    places[pool.blk_start.buf[pool.head[q]]] = 999
    with pytest.raises(ValueError, match='place index is out of range'):
        run([q], places)
    run([other], places)
    with pytest.raises(ValueError, match='affected word'):
        run([60], places)
    # a block chain that loops back on itself is refused, not followed forever
    nxt = np.array(pool.blk_next.view)
    nxt[pool.head[q]] = pool.head[q]
    with pytest.raises(ValueError, match='chain loops'):
        run([q], pool.place.view, nxt=nxt)
    head = np.array(pool.head)
    head[q] = 10 ** 6
    with pytest.raises(ValueError, match='block is out of range'):
        run([q], pool.place.view, head=head)


def assert_matches_dense(inv, tree, G, rng, density):
    """Generators and likelihoods equal the dense reference (FabMap1 on the matrix G)."""
    np.testing.assert_allclose(inv.dense(), G, rtol=1e-12, atol=1e-15)
    for _ in range(3):
        z = rng.random(len(tree.parent)) < density
        t0, t1 = fm.query_terms(z, tree, inv.pzge, inv.pzgne)
        ref = fm.loglik_dense_numpy(t0, t1, G)
        np.testing.assert_allclose(inv.loglik_words(np.flatnonzero(z)), ref, rtol=1e-9)
        np.testing.assert_allclose(inv.loglik(z), ref, rtol=1e-9)


@pytest.mark.parametrize('pzgne', [0.0, 0.05])
def test_places_added_and_states_updated_in_place_stay_exact(pzgne):
    rng = np.random.default_rng(21)
    v, density = 200, 0.1
    Z, _ = sample_tree_data(rng, v, 400, flip=0.3)
    Z &= rng.random(Z.shape) < 0.3
    tree = fm.train_chow_liu(Z)
    first = rng.random((25, v)) < density
    history = [[z] for z in first]
    inv = fm.InvertedPlaces(fm.SparsePlaces.from_observations(first, tree, pzgne=pzgne),
                            tree, pzgne=pzgne)

    def hand():
        rows = []
        for obs in history:
            g = tree.marginal.copy()
            for z in obs:
                g = fm.update_generator(g, z, pzgne=pzgne)
            rows.append(g)
        return np.asarray(rows)
    for _ in range(15):                                   # new places, one at a time
        z = rng.random(v) < density
        assert inv.add(np.flatnonzero(z)) == len(history)
        history.append([z])
    assert_matches_dense(inv, tree, hand(), rng, density)
    # places seen once become states seen many times; states gain more; enough removed
    # postings to make the index reclaim them
    for _ in range(400):
        L = int(rng.integers(len(history)))
        z = rng.random(v) < density
        inv.observe(L, np.flatnonzero(z))
        history[L].append(z)
    assert inv.compactions >= 1 and inv._cont.dead <= max(4096, inv._cont.live)
    G = hand()
    assert_matches_dense(inv, tree, G, rng, density)
    # a state given by its generator, and an index built in bulk from many-observation states
    L = inv.add_generator(G[3], len(history[3]))
    history.append(list(history[3]))
    assert_matches_dense(inv, tree, hand(), rng, density)
    counts = np.array([len(h) for h in history])
    bulk = fm.InvertedPlaces(fm.SparsePlaces.from_generators(hand(), counts, tree, pzgne=pzgne),
                             tree, pzgne=pzgne)
    assert_matches_dense(bulk, tree, hand(), rng, density)
    bulk.observe(0, np.flatnonzero(first[0]))
    history[0].append(first[0])
    assert_matches_dense(bulk, tree, hand(), rng, density)
    with pytest.raises(IndexError):
        inv.observe(len(history) + 5, [1])
    with pytest.raises(ValueError, match='outside the vocabulary'):
        inv.add([v])


def test_the_spanning_tree_in_c_equals_prim_in_numpy_ties_included():
    rng = np.random.default_rng(4)
    for W in (rng.random((60, 60)), rng.integers(0, 3, (60, 60)).astype(np.float64),
              fm.mutual_information(rng.random((100, 80)) < 0.2)):
        W = np.maximum(W, W.T)
        np.testing.assert_array_equal(fm.maximum_spanning_tree(W),
                                      fm.maximum_spanning_tree_numpy(W))
    assert fm.maximum_spanning_tree(np.zeros((1, 1))).tolist() == [0]


def test_pruned_chow_liu_is_the_dense_tree_when_nothing_needed_is_pruned():
    rng = np.random.default_rng(5)
    Z, truth = sample_tree_data(rng, 40, 3000, flip=0.15)
    Z = np.hstack([Z, rng.random((3000, 5)) < 0.3])     # 5 words linked to nothing
    dense = fm.train_chow_liu(Z)
    # blocks of 7 rows: the block-wise information equals the whole matrix
    np.testing.assert_allclose(fm.mutual_information(Z, (7, 14)),
                               fm.mutual_information(Z)[7:14], rtol=1e-6, atol=1e-7)
    for bound in (0.0, 1e-6):
        pruned = fm.train_chow_liu(Z, lower_bound=bound, block=7)
        np.testing.assert_array_equal(pruned.parent, dense.parent)
        np.testing.assert_allclose(pruned.cond1, dense.cond1)
    # a bound above the independent words' information: they hang from the root, the
    # true tree is kept
    pruned = fm.train_chow_liu(Z, lower_bound=0.05, block=7)
    edges = {frozenset((q, int(p))) for q, p in enumerate(pruned.parent[:40]) if q != p}
    assert edges == {frozenset((q, int(p))) for q, p in enumerate(truth) if q != p}
    assert set(pruned.parent[40:].tolist()) <= {pruned.root} | set(range(40, 45))
    assert (pruned.parent == np.arange(45)).sum() == 1            # one root: a tree
    with pytest.raises(ValueError, match='lower_bound'):
        fm.train_chow_liu(Z, lower_bound=-1.0)
    # the union-find's boundary: an edge naming a word past the vocabulary is refused
    with pytest.raises(ValueError, match='outside 0..v-1'):
        _bow.kruskal_forest(np.array([0], np.int32), np.array([5], np.int32),
                            np.zeros(1, np.uint8), 5)
    keep = np.zeros(3, np.uint8)
    assert _bow.kruskal_forest(np.array([0, 1, 0], np.int32), np.array([1, 2, 2], np.int32),
                               keep, 3) == 2 and keep.tolist() == [1, 1, 0]
