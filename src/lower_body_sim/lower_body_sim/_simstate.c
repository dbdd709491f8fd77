/* Helpers of _simloop's types (_simstate.h). */
#include "_simstate.h"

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
