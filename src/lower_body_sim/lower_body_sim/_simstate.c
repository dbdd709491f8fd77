/* Helpers of _simloop's types (_simstate.h). */
#include "_simstate.h"

#include <stdio.h>
#include <string.h>
#include <time.h>

int sim_hold(PyObject *obj, Buf *b, const char *fmt, Py_ssize_t n, int writable,
             const char *what)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &b->view, flags) < 0) { return -1; }
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (*f == '<' || *f == '=' || *f == '@') { f++; }
    int ok = b->view.ndim == 1 && (n < 0 || b->view.shape[0] == n);
    if (strcmp(fmt, "q") == 0) {
        ok = ok && (strcmp(f, "q") == 0 || strcmp(f, "l") == 0) && b->view.itemsize == 8;
    } else {
        ok = ok && strcmp(f, fmt) == 0;
    }
    if (!ok) {
        release(b);
        PyErr_Format(PyExc_TypeError, "%s: not a 1-d contiguous array of '%s'%s", what, fmt,
                     n < 0 ? "" : " of the expected length");
        return -1;
    }
    return 0;
}

long long sim_monotonic_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* One argument of bind(): a type whose instances are laid out as `size` says. */
static PyTypeObject *bound_type(PyObject *t, Py_ssize_t size, const char *name)
{
    char full[64];
    snprintf(full, sizeof full, "lower_body_sim._simloop.%s", name);
    if (!PyType_Check(t) || ((PyTypeObject *)t)->tp_basicsize != size
            || strcmp(((PyTypeObject *)t)->tp_name, full) != 0) {
        PyErr_Format(PyExc_TypeError, "bind: %s is not _simloop.%s", name, name);
        return NULL;
    }
    return (PyTypeObject *)t;
}

int sim_bind_types(SimTypes *types, PyObject *args)
{
    PyObject *b, *p, *l, *c, *k;
    if (!PyArg_ParseTuple(args, "OOOOO", &b, &p, &l, &c, &k)) { return -1; }
    SimTypes t = {
        bound_type(b, sizeof(StepBarrierObject), "StepBarrier"),
        bound_type(p, sizeof(ProbeRingObject), "ProbeRing"),
        bound_type(l, sizeof(CommandLayoutObject), "CommandLayout"),
        bound_type(c, sizeof(StepCounterObject), "StepCounter"),
        bound_type(k, sizeof(BodyCacheObject), "BodyCache"),
    };
    if (!t.barrier || !t.probe || !t.layout || !t.counter || !t.cache) { return -1; }
    PyTypeObject **old = (PyTypeObject **)types, **new = (PyTypeObject **)&t;
    for (int i = 0; i < 5; i++) {
        Py_INCREF(new[i]);
        Py_XSETREF(old[i], new[i]);
    }
    return 0;
}

int sim_bound(const SimTypes *types, const char *who)
{
    if (types->barrier == NULL) {
        PyErr_Format(PyExc_RuntimeError, "%s: bind() the state types first", who);
        return 0;
    }
    return 1;
}
