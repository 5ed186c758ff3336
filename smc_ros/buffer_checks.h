/*
 * buffer_checks.h: the Python-boundary checks both C extensions share (perception/_bow.c,
 * models/_planner.c). A buffer is taken only C-contiguous, with exactly the element type
 * asked for in this machine's byte order; a size product only if it fits in Py_ssize_t.
 */
#ifndef SMC_ROS_BUFFER_CHECKS_H
#define SMC_ROS_BUFFER_CHECKS_H

#include <Python.h>
#include <stdint.h>

/* a * b into *out, or a ValueError naming `what` when it does not fit in Py_ssize_t */
static inline int
checked_mul(Py_ssize_t a, Py_ssize_t b, Py_ssize_t *out, const char *what)
{
    if (a < 0 || b < 0 || __builtin_mul_overflow(a, b, out)) {
        PyErr_Format(PyExc_ValueError, "%s overflows (%zd x %zd)", what, a, b);
        return -1;
    }
    return 0;
}

/* Acquire `obj` as a C-contiguous buffer of `itemsize`-byte elements of struct code `code`
 * (an 8-byte 'q' or a 4-byte 'i' also as 'l'), or fail with a TypeError naming `name`.
 * The format must be one element code, optionally after a byte-order mark that means this
 * machine's order: '@' and '=' always, '<' on a little-endian host; '>' and '!' never. */
static inline int
get_buf(PyObject *obj, Py_buffer *view, char code, Py_ssize_t itemsize, int writable,
        const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a C-contiguous%s array", name,
                     writable ? " writable" : "");
        return -1;
    }
    const char *fmt = view->format ? view->format : "B";
    const char *c = fmt;
    const uint16_t probe = 1;
    int little = *(const uint8_t *)&probe == 1;
    if (*c == '@' || *c == '=' || (*c == '<' && little))
        c++;
    int ok = c[0] != '\0' && c[1] == '\0' && view->itemsize == itemsize &&
             (c[0] == code || (code == 'q' && c[0] == 'l' && itemsize == 8) ||
              (code == 'i' && c[0] == 'l' && itemsize == 4));
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "%s has element format '%s' (%zd B), expected '%c' (%zd B)",
                     name, fmt, view->itemsize, code, itemsize);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

#endif
