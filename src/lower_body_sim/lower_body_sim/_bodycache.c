/*
 * BodyCache in C: body_cache.BodyCache's API (that class is the reference): what the
 * physics read since its last step (q, v) and the shaping terms prepared for the next one
 * (K, c on the driven joints d), in arrays handed in at construction, and whether each is
 * current. A cache is retired when the driven joints change (the physics makes a new one).
 */
#include "_simstate.h"

#include <structmember.h>

static int Cache_init(BodyCacheObject *self, PyObject *args, PyObject *kwargs)
{
    static char *kwlist[] = {"q", "v", "d_idx", "k", "c", NULL};
    PyObject *q, *v, *d, *k, *c;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "OOOOO", kwlist, &q, &v, &d, &k, &c)) {
        return -1;
    }
    release(&self->q); release(&self->v); release(&self->d); release(&self->k);
    release(&self->c);
    if (sim_hold(q, &self->q, "d", -1, 1, "BodyCache: q") < 0) { return -1; }
    Py_ssize_t n = sim_len(&self->q);
    if (sim_hold(v, &self->v, "d", n, 1, "BodyCache: v") < 0
            || sim_hold(d, &self->d, "q", -1, 0, "BodyCache: d_idx") < 0) {
        release(&self->q); release(&self->v);
        return -1;
    }
    Py_ssize_t m = sim_len(&self->d);
    int ok = m <= n;
    for (Py_ssize_t j = 0; ok && j < m; j++) {
        ok = sim_q(&self->d)[j] >= 0 && sim_q(&self->d)[j] < n;
    }
    /* K: C-contiguous float64 m x m */
    if (ok && PyObject_GetBuffer(k, &self->k.view,
                                 PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) == 0) {
        self->k.held = 1;
        const char *f = self->k.view.format ? self->k.view.format : "B";
        if (*f == '<' || *f == '=' || *f == '@') { f++; }
        ok = self->k.view.ndim == 2 && self->k.view.shape[0] == m && self->k.view.shape[1] == m
             && f[0] == 'd' && f[1] == 0;
    } else {
        PyErr_Clear();
        ok = 0;
    }
    if (ok && sim_hold(c, &self->c, "d", m, 1, "BodyCache: c") < 0) { PyErr_Clear(); ok = 0; }
    if (!ok) {
        release(&self->q); release(&self->v); release(&self->d); release(&self->k);
        PyErr_SetString(PyExc_TypeError, "BodyCache: q, v of n float64, d_idx of m int64 "
                        "in [0, n), K float64 m x m, c float64 m");
        return -1;
    }
#define KEEP(field, value) Py_INCREF(value); Py_XSETREF(self->field, value)
    KEEP(q_obj, q); KEEP(v_obj, v); KEEP(d_obj, d); KEEP(k_obj, k); KEEP(c_obj, c);
#undef KEEP
    self->fresh = self->ready = self->retired = 0;
    return 0;
}

static PyObject *Cache_forget(BodyCacheObject *self, PyObject *Py_UNUSED(ignored))
{
    self->fresh = self->ready = 0;
    Py_RETURN_NONE;
}

static PyObject *Cache_retire(BodyCacheObject *self, PyObject *Py_UNUSED(ignored))
{
    self->fresh = self->ready = 0;
    self->retired = 1;
    Py_RETURN_NONE;
}

#define GETTER(name, expr) \
    static PyObject *Cache_get_##name(BodyCacheObject *self, void *c) { return expr; }
GETTER(q, Py_NewRef(self->q_obj))
GETTER(v, Py_NewRef(self->v_obj))
GETTER(d_idx, Py_NewRef(self->d_obj))
GETTER(k, Py_NewRef(self->k_obj))
GETTER(c, Py_NewRef(self->c_obj))
GETTER(fresh, PyBool_FromLong(self->fresh))
GETTER(ready, PyBool_FromLong(self->ready))
GETTER(retired, PyBool_FromLong(self->retired))
#undef GETTER

static int set_flag(int *flag, PyObject *value, int retired)
{
    if (value == NULL) {
        PyErr_SetString(PyExc_AttributeError, "BodyCache: a flag cannot be deleted");
        return -1;
    }
    int on = PyObject_IsTrue(value);
    if (on < 0) { return -1; }
    *flag = on && !retired;
    return 0;
}

static int Cache_set_fresh(BodyCacheObject *self, PyObject *value, void *c)
{
    return set_flag(&self->fresh, value, self->retired);
}

static int Cache_set_ready(BodyCacheObject *self, PyObject *value, void *c)
{
    return set_flag(&self->ready, value, self->retired);
}

static int Cache_traverse(BodyCacheObject *self, visitproc visit, void *arg)
{
    Py_VISIT(self->q_obj); Py_VISIT(self->v_obj); Py_VISIT(self->d_obj);
    Py_VISIT(self->k_obj); Py_VISIT(self->c_obj);
    return 0;
}

static int Cache_clear(BodyCacheObject *self)
{
    release(&self->q); release(&self->v); release(&self->d); release(&self->k);
    release(&self->c);
    Py_CLEAR(self->q_obj); Py_CLEAR(self->v_obj); Py_CLEAR(self->d_obj);
    Py_CLEAR(self->k_obj); Py_CLEAR(self->c_obj);
    return 0;
}

static void Cache_dealloc(BodyCacheObject *self)
{
    PyObject_GC_UnTrack(self);
    Cache_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Cache_methods[] = {
    {"forget", (PyCFunction)Cache_forget, METH_NOARGS, "the state changed: nothing current"},
    {"retire", (PyCFunction)Cache_retire, METH_NOARGS,
     "the driven joints changed: never current again"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Cache_getset[] = {
    {"q", (getter)Cache_get_q, NULL, "positions read since the last step", NULL},
    {"v", (getter)Cache_get_v, NULL, "velocities read since the last step", NULL},
    {"d_idx", (getter)Cache_get_d_idx, NULL, "the driven joints", NULL},
    {"k", (getter)Cache_get_k, NULL, "the shaping's K", NULL},
    {"c", (getter)Cache_get_c, NULL, "the shaping's c", NULL},
    {"fresh", (getter)Cache_get_fresh, (setter)Cache_set_fresh, "q, v are current", NULL},
    {"ready", (getter)Cache_get_ready, (setter)Cache_set_ready, "K, c are current", NULL},
    {"retired", (getter)Cache_get_retired, NULL, "replaced by another cache", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

PyTypeObject BodyCacheType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_sim._simloop.BodyCache",
    .tp_basicsize = sizeof(BodyCacheObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_BASETYPE,
    .tp_doc = "BodyCache(q, v, d_idx, k, c): body_cache.BodyCache in C.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Cache_init,
    .tp_dealloc = (destructor)Cache_dealloc,
    .tp_traverse = (traverseproc)Cache_traverse,
    .tp_clear = (inquiry)Cache_clear,
    .tp_methods = Cache_methods,
    .tp_getset = Cache_getset,
};
