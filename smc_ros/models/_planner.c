/*
 * smc_ros.models._planner: the sweeps of semi-Markov value iteration (smc_ros/models/planner.py).
 *
 * Q(s,a) = sum over links (s,a,s') of w * (R(s') + cont(s') V(s')), w = n/N(s,a) gamma^y;
 * Q = q_untried where (s,a) was never tried; V(s) = max_a Q(s,a), 0 where terminal.
 * Synchronous (Jacobi) sweeps until max |V_new - V| < tol or max_sweeps, summing the links
 * in their order, as the numpy reference (planner.value_iteration_numpy) does. Sizes and
 * indices are checked before the loop; the loop runs without the GIL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "buffer_checks.h"

static PyObject *
sweeps(PyObject *self, PyObject *args)
{
    PyObject *o[9];
    double q_untried, tol;
    Py_ssize_t num_actions, max_sweeps;
    (void)self;
    if (!PyArg_ParseTuple(args, "OOOOOOdOOndn", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &q_untried, &o[6], &o[7], &num_actions, &tol, &max_sweeps))
        return NULL;
    static const char *names[] = {"key", "dst", "w", "R", "cont", "untried", "V", "Q"};
    static const Py_ssize_t sizes[] = {8, 8, 8, 8, 8, 1, 8, 8};
    static const char codes[] = {'q', 'q', 'd', 'd', 'd', 'B', 'd', 'd'};
    Py_buffer b[8];
    for (int k = 0; k < 8; k++) {
        if (get_buf(o[k], &b[k], codes[k], sizes[k], k >= 6, names[k]) < 0) {
            while (k-- > 0)
                PyBuffer_Release(&b[k]);
            return NULL;
        }
    }
    PyObject *ret = NULL;
    Py_ssize_t nl = b[0].len / 8, ns = b[3].len / 8, na = num_actions, nsa = 0;
    const int64_t *key = b[0].buf, *dst = b[1].buf;
    const double *w = b[2].buf, *R = b[3].buf, *cont = b[4].buf;
    const uint8_t *untried = b[5].buf;
    double *V = b[6].buf, *Q = b[7].buf, *Vn = NULL;
    if (na >= 1 && checked_mul(ns, na, &nsa, "states x actions") < 0)
        goto done;
    if (na < 1 || max_sweeps < 1 || !(tol > 0) || b[1].len / 8 != nl || b[2].len / 8 != nl ||
        b[4].len / 8 != ns || b[5].len != nsa || b[6].len / 8 != ns ||
        b[7].len / 8 != nsa) {
        PyErr_SetString(PyExc_ValueError, "value iteration buffer sizes disagree");
        goto done;
    }
    for (Py_ssize_t l = 0; l < nl; l++)
        if (key[l] < 0 || key[l] >= nsa || dst[l] < 0 || dst[l] >= ns) {
            PyErr_SetString(PyExc_ValueError, "a link names a state or action out of range");
            goto done;
        }
    Vn = PyMem_RawMalloc((size_t)(ns ? ns : 1) * sizeof(double));
    if (!Vn) { PyErr_NoMemory(); goto done; }
    Py_ssize_t done_sweeps = 0;
    double residual = INFINITY;
    Py_BEGIN_ALLOW_THREADS
    while (done_sweeps < max_sweeps) {
        memset(Q, 0, (size_t)nsa * sizeof(double));
        for (Py_ssize_t l = 0; l < nl; l++) {
            const int64_t d = dst[l];
            Q[key[l]] += w[l] * (R[d] + cont[d] * V[d]);
        }
        residual = 0.0;
        for (Py_ssize_t s = 0; s < ns; s++) {
            double best = -INFINITY;
            for (Py_ssize_t a = 0; a < na; a++) {
                double *q = Q + s * na + a;
                if (untried[s * na + a])
                    *q = q_untried;
                if (*q > best)
                    best = *q;
            }
            if (cont[s] == 0.0)          /* terminal: the episode ended there */
                best = 0.0;
            Vn[s] = best;
        }
        for (Py_ssize_t s = 0; s < ns; s++) {
            double diff = fabs(Vn[s] - V[s]);
            if (diff > residual)
                residual = diff;
            V[s] = Vn[s];
        }
        done_sweeps++;
        if (residual < tol)
            break;
    }
    Py_END_ALLOW_THREADS
    ret = Py_BuildValue("nd", done_sweeps, residual);
done:
    PyMem_RawFree(Vn);
    for (int k = 0; k < 8; k++)
        PyBuffer_Release(&b[k]);
    return ret;
}

static PyMethodDef methods[] = {
    {"sweeps", sweeps, METH_VARARGS,
     "sweeps(key, dst, w, R, cont, untried, q_untried, V, Q, num_actions, tol, max_sweeps)"
     " -> (sweeps, residual); V (in: start, out: result) and Q are written in place"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_planner", "Semi-Markov value iteration sweeps in C.", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC
PyInit__planner(void)
{
    return PyModule_Create(&module);
}
