/*
 * smc_ros.perception._bow: the bag-of-words hot loops (nearest-word quantisation, FAB-MAP likelihoods).
 *
 * Every function takes C-contiguous buffers (numpy arrays) whose element type is checked
 * here against the buffer's format, and whose sizes are checked against each other before
 * any loop runs; the loops run with the GIL released. The Python wrappers in
 * smc_ros/perception/bag_of_words.py and fabmap.py validate shapes first and hold a numpy
 * reference implementation that the tests hold these functions equal to.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "buffer_checks.h"

/* --- buffer helpers ------------------------------------------------------------------- */

typedef struct {
    PyObject *obj;
    Py_buffer *view;
    char code;
    Py_ssize_t itemsize;
    int writable;
    const char *name;
} BufSpec;

/* Acquire every buffer of specs, or none (releasing those already taken) and fail. */
static int
get_all(BufSpec *specs, int n)
{
    for (int k = 0; k < n; k++) {
        if (get_buf(specs[k].obj, specs[k].view, specs[k].code, specs[k].itemsize,
                    specs[k].writable, specs[k].name) < 0) {
            while (k-- > 0)
                PyBuffer_Release(specs[k].view);
            return -1;
        }
    }
    return 0;
}

static void
release_all(BufSpec *specs, int n)
{
    for (int k = 0; k < n; k++)
        PyBuffer_Release(specs[k].view);
}

static inline int
hamming(const uint8_t *a, const uint8_t *b, Py_ssize_t nbytes)
{
    int d = 0;
    Py_ssize_t k = 0;
    for (; k + 8 <= nbytes; k += 8) {
        uint64_t x, y;
        memcpy(&x, a + k, 8);
        memcpy(&y, b + k, 8);
        d += __builtin_popcountll(x ^ y);
    }
    for (; k < nbytes; k++)
        d += __builtin_popcount((unsigned)(a[k] ^ b[k]));
    return d;
}

/* The arguments of both brute-force searches: (desc, words, width, out_idx, out_dist), desc
 * and words of element `code` (`size` bytes) and `width` elements per row, out_dist of
 * element `dist_code`. Acquires the four buffers into v[] (released by the caller) and
 * sets n (queries) and nw (words); or fails with everything released. */

static int
nearest_args(PyObject *args, char code, Py_ssize_t size, char dist_code, const char *width_name,
             Py_buffer v[4], Py_ssize_t *width, Py_ssize_t *n, Py_ssize_t *nw)
{
    PyObject *o_desc, *o_words, *o_idx, *o_dist;
    if (!PyArg_ParseTuple(args, "OOnOO", &o_desc, &o_words, width, &o_idx, &o_dist))
        return -1;
    if (*width <= 0) {
        PyErr_Format(PyExc_ValueError, "%s must be positive", width_name);
        return -1;
    }
    BufSpec specs[] = {{o_desc, &v[0], code, size, 0, "descriptors"},
                       {o_words, &v[1], code, size, 0, "words"},
                       {o_idx, &v[2], 'i', 4, 1, "out_index"},
                       {o_dist, &v[3], dist_code, 4, 1, "out_distance"}};
    if (get_all(specs, 4) < 0)
        return -1;
    Py_ssize_t row;
    if (checked_mul(*width, size, &row, width_name) < 0) {
        release_all(specs, 4);
        return -1;
    }
    *n = v[0].len / row;
    *nw = v[1].len / row;
    if (v[0].len % row || v[1].len % row || *nw == 0 || v[2].len / 4 != *n ||
        v[3].len / 4 != *n) {
        PyErr_SetString(PyExc_ValueError, "descriptor, word and output sizes disagree");
        release_all(specs, 4);
        return -1;
    }
    return 0;
}

static void
release4(Py_buffer v[4])
{
    for (int k = 0; k < 4; k++)
        PyBuffer_Release(&v[k]);
}

/* --- hamming_nearest(desc u8[N*B], words u8[V*B], nbytes, out_idx i32[N], out_dist i32[N]) */

static PyObject *
hamming_nearest(PyObject *self, PyObject *args)
{
    Py_buffer b[4];
    Py_ssize_t nbytes, n, v;
    (void)self;
    if (nearest_args(args, 'B', 1, 'i', "nbytes", b, &nbytes, &n, &v) < 0)
        return NULL;
    const uint8_t *dp = b[0].buf, *wp = b[1].buf;
    int32_t *ip = b[2].buf, *dist = b[3].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        int best = INT_MAX, arg = 0;
        const uint8_t *q = dp + i * nbytes;
        for (Py_ssize_t j = 0; j < v; j++) {
            int h = hamming(q, wp + j * nbytes, nbytes);
            if (h < best) { best = h; arg = (int)j; }
        }
        ip[i] = arg;
        dist[i] = best;
    }
    Py_END_ALLOW_THREADS
    release4(b);
    Py_RETURN_NONE;
}

/* --- hamming_nearest_ivf: search only the word lists of the nprobe nearest coarse centres
 * coarse u8[C*B]; offsets i32[C+1] into members i32[...] (word ids); words u8[V*B] */

static PyObject *
hamming_nearest_ivf(PyObject *self, PyObject *args)
{
    PyObject *o_desc, *o_coarse, *o_off, *o_mem, *o_words, *o_idx, *o_dist;
    Py_ssize_t nbytes, nprobe;
    (void)self;
    if (!PyArg_ParseTuple(args, "OOOOOnnOO", &o_desc, &o_coarse, &o_off, &o_mem, &o_words,
                          &nbytes, &nprobe, &o_idx, &o_dist))
        return NULL;
    if (nbytes <= 0 || nprobe <= 0 || nprobe > 64) {
        PyErr_SetString(PyExc_ValueError, "need nbytes > 0 and 0 < nprobe <= 64");
        return NULL;
    }
    Py_buffer d, c, off, mem, w, oi, od;
    BufSpec specs[] = {{o_desc, &d, 'B', 1, 0, "descriptors"}, {o_coarse, &c, 'B', 1, 0, "coarse"},
                       {o_off, &off, 'i', 4, 0, "offsets"}, {o_mem, &mem, 'i', 4, 0, "members"},
                       {o_words, &w, 'B', 1, 0, "words"}, {o_idx, &oi, 'i', 4, 1, "out_index"},
                       {o_dist, &od, 'i', 4, 1, "out_distance"}};
    if (get_all(specs, 7) < 0)
        return NULL;
    Py_ssize_t n = d.len / nbytes, nc = c.len / nbytes, v = w.len / nbytes;
    Py_ssize_t nmem = mem.len / 4;
    const int32_t *offs = off.buf, *members = mem.buf;
    if (d.len % nbytes || c.len % nbytes || w.len % nbytes || nc == 0 ||
        off.len / 4 != nc + 1 || oi.len / 4 != n || od.len / 4 != n) {
        PyErr_SetString(PyExc_ValueError, "ivf buffer sizes disagree");
        goto fail;
    }
    if (offs[0] != 0 || offs[nc] != nmem) {
        PyErr_SetString(PyExc_ValueError, "ivf offsets must start at 0 and end at len(members)");
        goto fail;
    }
    for (Py_ssize_t k = 0; k < nc; k++)
        if (offs[k + 1] < offs[k]) {
            PyErr_SetString(PyExc_ValueError, "ivf offsets must not decrease");
            goto fail;
        }
    for (Py_ssize_t k = 0; k < nmem; k++)
        if (members[k] < 0 || members[k] >= v) {
            PyErr_SetString(PyExc_ValueError, "ivf member out of range");
            goto fail;
        }
    if (nprobe > nc) nprobe = nc;
    const uint8_t *dp = d.buf, *cp = c.buf, *wp = w.buf;
    int32_t *ip = oi.buf, *dist = od.buf;
    Py_BEGIN_ALLOW_THREADS
    int pd[64], pc[64];
    for (Py_ssize_t i = 0; i < n; i++) {
        const uint8_t *q = dp + i * nbytes;
        int np = 0;
        for (Py_ssize_t k = 0; k < nc; k++) {      /* keep the nprobe nearest centres */
            int h = hamming(q, cp + k * nbytes, nbytes);
            if (np < nprobe || h < pd[np - 1]) {
                int pos = np < nprobe ? np++ : np - 1;
                while (pos > 0 && pd[pos - 1] > h) { pd[pos] = pd[pos - 1]; pc[pos] = pc[pos - 1]; pos--; }
                pd[pos] = h;
                pc[pos] = (int)k;
            }
        }
        int best = INT_MAX, arg = 0;
        for (int p = 0; p < np; p++)
            for (int32_t m = offs[pc[p]]; m < offs[pc[p] + 1]; m++) {
                int h = hamming(q, wp + (Py_ssize_t)members[m] * nbytes, nbytes);
                if (h < best || (h == best && members[m] < arg)) { best = h; arg = members[m]; }
            }
        ip[i] = best == INT_MAX ? -1 : arg;
        dist[i] = best;
    }
    Py_END_ALLOW_THREADS
    release_all(specs, 7);
    Py_RETURN_NONE;
fail:
    release_all(specs, 7);
    return NULL;
}

/* --- l2_nearest(desc f32[N*D], words f32[V*D], dim, out_idx i32[N], out_dist f32[N]) ---- */

static PyObject *
l2_nearest(PyObject *self, PyObject *args)
{
    Py_buffer b[4];
    Py_ssize_t dim, n, v;
    (void)self;
    if (nearest_args(args, 'f', 4, 'f', "dim", b, &dim, &n, &v) < 0)
        return NULL;
    const float *dp = b[0].buf, *wp = b[1].buf;
    int32_t *ip = b[2].buf;
    float *dist = b[3].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        double best = INFINITY;
        int arg = 0;
        const float *q = dp + i * dim;
        for (Py_ssize_t j = 0; j < v; j++) {
            const float *r = wp + j * dim;
            double s = 0.0;
            for (Py_ssize_t k = 0; k < dim; k++) {
                double t = (double)q[k] - (double)r[k];
                s += t * t;
            }
            if (s < best) { best = s; arg = (int)j; }
        }
        ip[i] = arg;
        dist[i] = (float)sqrt(best);
    }
    Py_END_ALLOW_THREADS
    release4(b);
    Py_RETURN_NONE;
}

/* --- fabmap_dense(t0 f64[V], t1 f64[V], gen f64[M*V], out f64[M])
 * log p(Z | L) = sum_q log(t0[q] + g[L,q] * (t1[q] - t0[q])), where t_e[q] is
 * p(z_q | e_q = e, z_p(q)) for the query Z (computed per query, O(V), by the caller). */

static PyObject *
fabmap_dense(PyObject *self, PyObject *args)
{
    PyObject *o_t0, *o_t1, *o_g, *o_out;
    (void)self;
    if (!PyArg_ParseTuple(args, "OOOO", &o_t0, &o_t1, &o_g, &o_out))
        return NULL;
    Py_buffer t0, t1, g, out;
    BufSpec specs[] = {{o_t0, &t0, 'd', 8, 0, "t0"}, {o_t1, &t1, 'd', 8, 0, "t1"},
                       {o_g, &g, 'd', 8, 0, "generators"}, {o_out, &out, 'd', 8, 1, "out"}};
    if (get_all(specs, 4) < 0)
        return NULL;
    Py_ssize_t v = t0.len / 8, m = out.len / 8, mv;
    PyObject *ret = NULL;
    if (checked_mul(m, v, &mv, "places x words") < 0)
        goto done;
    if (v == 0 || t1.len / 8 != v || g.len / 8 != mv) {
        PyErr_SetString(PyExc_ValueError, "t0, t1, generators and out sizes disagree");
        goto done;
    }
    const double *a = t0.buf, *b = t1.buf, *gp = g.buf;
    double *op = out.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t l = 0; l < m; l++) {
        const double *row = gp + l * v;
        double s = 0.0;
        for (Py_ssize_t q = 0; q < v; q++)
            s += log(a[q] + row[q] * (b[q] - a[q]));
        op[l] = s;
    }
    Py_END_ALLOW_THREADS
    ret = Py_None;
    Py_INCREF(ret);
done:
    release_all(specs, 4);
    return ret;
}

/* --- fabmap_sparse(base f64[K], delta_dense f64[V] or empty, place_base i32[M],
 *                   indptr i64[M+1], words i32[nnz], values f64[nnz] or empty,
 *                   t0 f64[V], t1 f64[V], gdef f64[K*V] or empty, out f64[M])
 * Exact log-likelihoods of places stored sparsely: place L has a default generator row
 * gdef[k_L] (one of K defaults, e.g. by number of observations) except at its listed
 * words, where its generator is values[j] (continuous), or, when values is empty, the
 * single-observation "present" value whose log-ratio is delta_dense[q].
 *   out[L] = base[k_L] + sum_{j in L} ( values empty ? delta_dense[q_j]
 *            : log(t0+values[j](t1-t0)) - log(t0+gdef[k_L,q](t1-t0)) ) */

static PyObject *
fabmap_sparse(PyObject *self, PyObject *args)
{
    PyObject *o_base, *o_delta, *o_pb, *o_ptr, *o_words, *o_vals, *o_t0, *o_t1, *o_gdef, *o_out;
    (void)self;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO", &o_base, &o_delta, &o_pb, &o_ptr, &o_words,
                          &o_vals, &o_t0, &o_t1, &o_gdef, &o_out))
        return NULL;
    Py_buffer base, delta, pb, ptr, words, vals, t0, t1, gdef, out;
    BufSpec specs[] = {{o_base, &base, 'd', 8, 0, "base"}, {o_delta, &delta, 'd', 8, 0, "delta"},
                       {o_pb, &pb, 'i', 4, 0, "place_default"}, {o_ptr, &ptr, 'q', 8, 0, "indptr"},
                       {o_words, &words, 'i', 4, 0, "words"}, {o_vals, &vals, 'd', 8, 0, "values"},
                       {o_t0, &t0, 'd', 8, 0, "t0"}, {o_t1, &t1, 'd', 8, 0, "t1"},
                       {o_gdef, &gdef, 'd', 8, 0, "defaults"}, {o_out, &out, 'd', 8, 1, "out"}};
    if (get_all(specs, 10) < 0)
        return NULL;
    Py_ssize_t nk = base.len / 8, m = out.len / 8, v = t0.len / 8, nnz = words.len / 4;
    int continuous = vals.len > 0;
    const int64_t *ip = ptr.buf;
    const int32_t *wp = words.buf, *kp = pb.buf;
    Py_ssize_t nkv;
    if (checked_mul(nk, v, &nkv, "defaults x words") < 0)
        goto fail;
    if (v == 0 || t1.len / 8 != v || pb.len / 4 != m || ptr.len / 8 != m + 1 || nk == 0 ||
        (continuous ? (vals.len / 8 != nnz || gdef.len / 8 != nkv) : delta.len / 8 != v)) {
        PyErr_SetString(PyExc_ValueError, "sparse fabmap buffer sizes disagree");
        goto fail;
    }
    if (ip[0] != 0 || ip[m] != nnz) {
        PyErr_SetString(PyExc_ValueError, "indptr must start at 0 and end at len(words)");
        goto fail;
    }
    for (Py_ssize_t l = 0; l < m; l++)
        if (ip[l + 1] < ip[l] || kp[l] < 0 || kp[l] >= nk) {
            PyErr_SetString(PyExc_ValueError, "indptr decreases or a place default is out of range");
            goto fail;
        }
    for (Py_ssize_t j = 0; j < nnz; j++)
        if (wp[j] < 0 || wp[j] >= v) {
            PyErr_SetString(PyExc_ValueError, "a word index is out of range");
            goto fail;
        }
    const double *bp = base.buf, *dp = delta.buf, *vp = vals.buf, *a = t0.buf, *b = t1.buf;
    const double *gd = gdef.buf;
    double *op = out.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t l = 0; l < m; l++) {
        double s = bp[kp[l]];
        if (continuous) {
            const double *row = gd + (Py_ssize_t)kp[l] * v;
            for (int64_t j = ip[l]; j < ip[l + 1]; j++) {
                int32_t q = wp[j];
                double diff = b[q] - a[q];
                s += log(a[q] + vp[j] * diff) - log(a[q] + row[q] * diff);
            }
        } else {
            for (int64_t j = ip[l]; j < ip[l + 1]; j++)
                s += dp[wp[j]];
        }
        op[l] = s;
    }
    Py_END_ALLOW_THREADS
    release_all(specs, 10);
    Py_RETURN_NONE;
fail:
    release_all(specs, 10);
    return NULL;
}

/* --- mutual_information(n11 f32[R*V] pair counts of words row0..row0+R-1 with all V words,
 *                        counts i32[V], n, out f32[R*V], row0)
 * I(a,b) = (1/n) [sum_cells T(n_ij) - T(n_a) - T(n - n_a) - T(n_b) - T(n - n_b) + T(n)],
 * T(k) = k ln k tabulated for k = 0..n; out may be n11 itself (in place); I(a,a) = 0.
 * A block of rows at a time keeps Chow-Liu training's memory to one block when the caller
 * prunes (fabmap.train_chow_liu). */

static PyObject *
mutual_information(PyObject *self, PyObject *args)
{
    PyObject *o_n11, *o_c, *o_out;
    Py_ssize_t n, row0;
    (void)self;
    if (!PyArg_ParseTuple(args, "OOnOn", &o_n11, &o_c, &n, &o_out, &row0))
        return NULL;
    if (n <= 0 || n > (1 << 24)) {
        PyErr_SetString(PyExc_ValueError, "n must be in 1..2^24");
        return NULL;
    }
    Py_buffer b11, bc, bo;
    BufSpec specs[] = {{o_n11, &b11, 'f', 4, 0, "pair_counts"}, {o_c, &bc, 'i', 4, 0, "counts"},
                       {o_out, &bo, 'f', 4, 1, "out"}};
    if (get_all(specs, 3) < 0)
        return NULL;
    Py_ssize_t v = bc.len / 4;
    const float *c11 = b11.buf;
    const int32_t *c = bc.buf;
    float *out = bo.buf;
    double *T = NULL;
    Py_ssize_t r = v > 0 ? b11.len / 4 / v : 0, rv;
    if (checked_mul(r, v, &rv, "rows x words") < 0) {
        release_all(specs, 3);
        return NULL;
    }
    if (v == 0 || b11.len / 4 != rv || bo.len / 4 != rv || row0 < 0 || row0 > v - r) {
        PyErr_SetString(PyExc_ValueError, "pair counts, counts, out sizes and row0 disagree");
        goto fail;
    }
    for (Py_ssize_t i = 0; i < v; i++)
        if (c[i] < 0 || c[i] > n) {
            PyErr_SetString(PyExc_ValueError, "a word count is outside 0..n");
            goto fail;
        }
    T = PyMem_RawMalloc((size_t)(n + 1) * sizeof(double));
    if (!T) { PyErr_NoMemory(); goto fail; }
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    T[0] = 0.0;
    for (Py_ssize_t k = 1; k <= n; k++)
        T[k] = (double)k * log((double)k);
    const double inv = 1.0 / (double)n, tn = T[n];
    for (Py_ssize_t r_ = 0; r_ < r && !bad; r_++) {
        const Py_ssize_t i = row0 + r_;
        const int ci = c[i];
        const double mi_ = T[ci] + T[n - ci];
        const float *row = c11 + r_ * v;
        float *orow = out + r_ * v;
        for (Py_ssize_t j = 0; j < v; j++) {
            const long n11 = lrintf(row[j]);
            const int cj = c[j];
            const long n10 = ci - n11, n01 = cj - n11, n00 = n - n11 - n10 - n01;
            if (n11 < 0 || n10 < 0 || n01 < 0 || n00 < 0) { bad = 1; break; }
            double s = T[n11] + T[n10] + T[n01] + T[n00] - mi_ - T[cj] - T[n - cj] + tn;
            s *= inv;
            orow[j] = (float)(s > 0.0 && i != j ? s : 0.0);
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(T);
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "pair counts are inconsistent with the word counts");
        release_all(specs, 3);
        return NULL;
    }
    release_all(specs, 3);
    Py_RETURN_NONE;
fail:
    release_all(specs, 3);
    return NULL;
}

/* --- fabmap_postings(out f64[M], affected i32[A], a0 f64[A], a1 f64[A],
 *                     head i64[V], blk_start i64[B], blk_fill i64[B], blk_next i64[B],
 *                     place i32[P], value f64[P or 0], dflt f64[P or 0], c0 f64[P or 0])
 * The FabMap2-like exact update through the block-chained inverted index of
 * fabmap.InvertedPlaces. Word q's postings are the blocks head[q], blk_next[head[q]], ...
 * (-1 ends a chain); block b holds postings blk_start[b] .. blk_start[b] + blk_fill[b] - 1.
 * A posting whose place is negative was removed (a place re-listed when its generator
 * gained an observation) and is skipped.
 *   binary (value empty):  out[place] += a0[a]                       (a per-word constant)
 *   continuous:            out[place] += log(a0 + value a1) - log(a0 + dflt a1) - c0
 * with a0 = t0 and a1 = t1 - t0 of the affected word in the continuous case. */

static PyObject *
fabmap_postings(PyObject *self, PyObject *args)
{
    PyObject *o[12];
    (void)self;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9], &o[10], &o[11]))
        return NULL;
    Py_buffer out, aff, a0, a1, head, bstart, bfill, bnext, place, val, dflt, c0;
    BufSpec specs[] = {{o[0], &out, 'd', 8, 1, "out"}, {o[1], &aff, 'i', 4, 0, "affected"},
                       {o[2], &a0, 'd', 8, 0, "a0"}, {o[3], &a1, 'd', 8, 0, "a1"},
                       {o[4], &head, 'q', 8, 0, "head"}, {o[5], &bstart, 'q', 8, 0, "blk_start"},
                       {o[6], &bfill, 'q', 8, 0, "blk_fill"}, {o[7], &bnext, 'q', 8, 0, "blk_next"},
                       {o[8], &place, 'i', 4, 0, "place"}, {o[9], &val, 'd', 8, 0, "value"},
                       {o[10], &dflt, 'd', 8, 0, "dflt"}, {o[11], &c0, 'd', 8, 0, "c0"}};
    if (get_all(specs, 12) < 0)
        return NULL;
    const Py_ssize_t m = out.len / 8, na = aff.len / 4, v = head.len / 8,
                     nb = bstart.len / 8, np_ = place.len / 4;
    const int continuous = val.len > 0;
    if (a0.len / 8 != na || (continuous && a1.len / 8 != na) || bfill.len / 8 != nb ||
        bnext.len / 8 != nb || (continuous && (val.len / 8 != np_ || dflt.len / 8 != np_ ||
                                               c0.len / 8 != np_))) {
        PyErr_SetString(PyExc_ValueError, "posting buffer sizes disagree");
        release_all(specs, 12);
        return NULL;
    }
    const int32_t *ap = aff.buf, *pp = place.buf;
    const int64_t *hp = head.buf, *sp = bstart.buf, *fp = bfill.buf, *xp = bnext.buf;
    const double *c_a = a0.buf, *c_b = a1.buf, *vp = val.buf, *dp = dflt.buf, *zp = c0.buf;
    double *op = out.buf;
    /* Only what this query visits is checked: each affected word, each block of its chain
     * (in range, its postings inside the pool, the chain no longer than the block count, so
     * a cycle cannot loop forever), each place read. On a bad entry ValueError is raised
     * and ``out`` holds a partial sum that must not be used. */
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t a = 0; a < na && !bad; a++) {
        const int32_t q = ap[a];
        if (q < 0 || q >= v) { bad = 1; break; }
        const double x = c_a[a], d = continuous ? c_b[a] : 0.0;
        Py_ssize_t steps = 0;
        for (int64_t blk = hp[q]; blk >= 0 && !bad; blk = xp[blk]) {
            if (blk >= nb || ++steps > nb || sp[blk] < 0 || fp[blk] < 0 ||
                sp[blk] > np_ - fp[blk]) { bad = 2; break; }
            const int64_t j0 = sp[blk], j1 = sp[blk] + fp[blk];
            for (int64_t j = j0; j < j1; j++) {
                const int32_t l = pp[j];
                if (l < 0)
                    continue;
                if (l >= m) { bad = 3; break; }
                op[l] += continuous ? log(x + vp[j] * d) - log(x + dp[j] * d) - zp[j] : x;
            }
        }
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        PyErr_SetString(PyExc_ValueError, bad == 1 ? "an affected word is out of range" :
                        bad == 2 ? "a posting block is out of range or its chain loops" :
                        "a place index is out of range");
        release_all(specs, 12);
        return NULL;
    }
    release_all(specs, 12);
    Py_RETURN_NONE;
}

/* --- max_spanning_tree(W f32[V*V] or f64[V*V], parent out i64[V])
 * Prim's algorithm on a dense symmetric weight matrix, O(V^2), rooted at the first vertex
 * (row-major) of the heaviest off-diagonal edge; a vertex joins at the first of the
 * heaviest candidates and a parent changes only for a strictly heavier edge, exactly as
 * fabmap.maximum_spanning_tree_numpy, which the tests hold it equal to. */

/* One pass per added vertex over the vertices still outside (kept in a compact list, so
 * the pass never tests membership): relax each by the new vertex's row and pick the next,
 * the heaviest with ties to the lowest index, as numpy's argmax does. */
#define PRIM_BODY(T)                                                                     \
    do {                                                                                 \
        const T *w = (const T *)wb.buf;                                                  \
        Py_ssize_t root = 0;                                                             \
        double top = -INFINITY;                                                          \
        for (Py_ssize_t i = 0; i < v; i++)                                               \
            for (Py_ssize_t j = 0; j < v; j++)                                           \
                if (i != j && (double)w[i * v + j] > top) { top = w[i * v + j]; root = i; } \
        Py_ssize_t nout = 0;                                                             \
        for (Py_ssize_t i = 0; i < v; i++) {                                             \
            par[i] = root;                                                               \
            best[i] = -INFINITY;                                                         \
            if (i != root)                                                               \
                out[nout++] = i;                                                         \
        }                                                                                \
        Py_ssize_t q = root;                                                             \
        while (nout > 0) {                                                               \
            const T *row = w + q * v;                                                    \
            Py_ssize_t pick = -1, at = 0;                                                \
            double bq = -INFINITY;                                                       \
            for (Py_ssize_t k = 0; k < nout; k++) {                                      \
                const Py_ssize_t i = out[k];                                             \
                const double x = (double)row[i];                                         \
                if (x > best[i]) { best[i] = x; par[i] = q; }                            \
                if (pick < 0 || best[i] > bq || (best[i] == bq && i < pick)) {           \
                    pick = i; bq = best[i]; at = k;                                      \
                }                                                                        \
            }                                                                            \
            out[at] = out[--nout];                                                       \
            q = pick;                                                                    \
        }                                                                                \
    } while (0)

static PyObject *
max_spanning_tree(PyObject *self, PyObject *args)
{
    PyObject *o_w, *o_par;
    (void)self;
    if (!PyArg_ParseTuple(args, "OO", &o_w, &o_par))
        return NULL;
    Py_buffer wb, pb;
    int is_f32 = 1;
    if (get_buf(o_w, &wb, 'f', 4, 0, "weights") < 0) {
        PyErr_Clear();
        is_f32 = 0;
        if (get_buf(o_w, &wb, 'd', 8, 0, "weights (float32 or float64)") < 0)
            return NULL;
    }
    if (get_buf(o_par, &pb, 'q', 8, 1, "parent") < 0) {
        PyBuffer_Release(&wb);
        return NULL;
    }
    const Py_ssize_t v = pb.len / 8;
    Py_ssize_t vv;
    if (checked_mul(v, v, &vv, "words x words") < 0 || v < 1 || wb.len / wb.itemsize != vv) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "weights must be V x V for a parent array of V");
        PyBuffer_Release(&wb);
        PyBuffer_Release(&pb);
        return NULL;
    }
    int64_t *par = pb.buf;
    Py_ssize_t *out = PyMem_RawMalloc((size_t)v * sizeof(Py_ssize_t));
    double *best = PyMem_RawMalloc((size_t)v * sizeof(double));
    if (!out || !best) {
        PyMem_RawFree(out);
        PyMem_RawFree(best);
        PyBuffer_Release(&wb);
        PyBuffer_Release(&pb);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    if (v == 1)
        par[0] = 0;
    else if (is_f32)
        PRIM_BODY(float);
    else
        PRIM_BODY(double);
    Py_END_ALLOW_THREADS
    PyMem_RawFree(out);
    PyMem_RawFree(best);
    PyBuffer_Release(&wb);
    PyBuffer_Release(&pb);
    Py_RETURN_NONE;
}

/* --- kruskal_forest(ei i32[E], ej i32[E], keep u8[E] out, v)
 * Edges already sorted heaviest first: keep[e] = 1 when edge e joins two components
 * (union-find with path halving and union by size). Returns the number kept. */

static PyObject *
kruskal_forest(PyObject *self, PyObject *args)
{
    PyObject *o_i, *o_j, *o_k;
    Py_ssize_t v;
    (void)self;
    if (!PyArg_ParseTuple(args, "OOOn", &o_i, &o_j, &o_k, &v))
        return NULL;
    if (v < 1 || v > INT32_MAX) {
        PyErr_SetString(PyExc_ValueError, "v must be in 1..2^31-1");
        return NULL;
    }
    Py_buffer bi, bj, bk;
    BufSpec specs[] = {{o_i, &bi, 'i', 4, 0, "edge_i"}, {o_j, &bj, 'i', 4, 0, "edge_j"},
                       {o_k, &bk, 'B', 1, 1, "keep"}};
    if (get_all(specs, 3) < 0)
        return NULL;
    const Py_ssize_t ne = bi.len / 4;
    const int32_t *ei = bi.buf, *ej = bj.buf;
    uint8_t *keep = bk.buf;
    if (bj.len / 4 != ne || bk.len != ne) {
        PyErr_SetString(PyExc_ValueError, "edge arrays disagree in length");
        release_all(specs, 3);
        return NULL;
    }
    for (Py_ssize_t e = 0; e < ne; e++)
        if (ei[e] < 0 || ei[e] >= v || ej[e] < 0 || ej[e] >= v) {
            PyErr_SetString(PyExc_ValueError, "an edge names a word outside 0..v-1");
            release_all(specs, 3);
            return NULL;
        }
    int32_t *up = PyMem_RawMalloc((size_t)v * sizeof(int32_t));
    int32_t *size = PyMem_RawMalloc((size_t)v * sizeof(int32_t));
    if (!up || !size) {
        PyMem_RawFree(up);
        PyMem_RawFree(size);
        release_all(specs, 3);
        return PyErr_NoMemory();
    }
    Py_ssize_t kept = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < v; i++) { up[i] = (int32_t)i; size[i] = 1; }
    for (Py_ssize_t e = 0; e < ne; e++) {
        int32_t a = ei[e], b = ej[e];
        while (up[a] != a) { up[a] = up[up[a]]; a = up[a]; }
        while (up[b] != b) { up[b] = up[up[b]]; b = up[b]; }
        keep[e] = a != b;
        if (a == b)
            continue;
        if (size[a] < size[b]) { int32_t t = a; a = b; b = t; }
        up[b] = a;
        size[a] += size[b];
        kept++;
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(up);
    PyMem_RawFree(size);
    release_all(specs, 3);
    return PyLong_FromSsize_t(kept);
}

static PyMethodDef methods[] = {
    {"hamming_nearest", hamming_nearest, METH_VARARGS,
     "hamming_nearest(desc, words, nbytes, out_index, out_distance): brute-force nearest word"},
    {"hamming_nearest_ivf", hamming_nearest_ivf, METH_VARARGS,
     "hamming_nearest_ivf(desc, coarse, offsets, members, words, nbytes, nprobe, out_index, "
     "out_distance): nearest word among the lists of the nprobe nearest coarse centres"},
    {"l2_nearest", l2_nearest, METH_VARARGS,
     "l2_nearest(desc, words, dim, out_index, out_distance): brute-force nearest word (L2)"},
    {"fabmap_dense", fabmap_dense, METH_VARARGS,
     "fabmap_dense(t0, t1, generators, out): log p(Z|L) for every row of generators"},
    {"fabmap_sparse", fabmap_sparse, METH_VARARGS,
     "fabmap_sparse(base, delta, place_default, indptr, words, values, t0, t1, defaults, out)"},
    {"fabmap_postings", fabmap_postings, METH_VARARGS,
     "fabmap_postings(out, affected, a0, a1, head, blk_start, blk_fill, blk_next, place, "
     "value, dflt, c0): FabMap2-like update through a block-chained inverted index"},
    {"mutual_information", mutual_information, METH_VARARGS,
     "mutual_information(pair_counts, counts, n, out, row0): mutual information of a block of "
     "rows with every word, from counts"},
    {"max_spanning_tree", max_spanning_tree, METH_VARARGS,
     "max_spanning_tree(weights, parent): Prim's maximum spanning tree of a dense matrix"},
    {"kruskal_forest", kruskal_forest, METH_VARARGS,
     "kruskal_forest(edge_i, edge_j, keep, v): the edges (sorted heaviest first) of a maximum "
     "spanning forest"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_bow",
    "Bag-of-words hot loops in C (see smc_ros.perception.bag_of_words and .fabmap).", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC
PyInit__bow(void)
{
    return PyModule_Create(&module);
}
