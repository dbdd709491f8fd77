/*
 * ProbeRing in C: probe.ProbeRing's API and behaviour (that class is the reference;
 * test_sim_state.py compares both). The publish times, step numbers and answer counts of
 * the last PROBE_RING steps live here; the latency samples in two int64 arrays handed in
 * at construction (the probe's statistics and file read them).
 */
#include "_simstate.h"

static int Probe_init(ProbeRingObject *self, PyObject *args, PyObject *kwargs)
{
    static char *kwlist[] = {"n_driven", "dt_ns", "at_ns", "lat_ns", NULL};
    long long n_driven, dt_ns;
    PyObject *at, *lat;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "LLOO", kwlist, &n_driven, &dt_ns, &at,
                                     &lat)) {
        return -1;
    }
    if (dt_ns <= 0) {
        PyErr_SetString(PyExc_ValueError, "ProbeRing: dt_ns > 0");
        return -1;
    }
    release(&self->at);
    release(&self->lat);
    if (sim_hold(at, &self->at, "q", -1, 1, "ProbeRing: at_ns") < 0
            || sim_hold(lat, &self->lat, "q", sim_len(&self->at), 1, "ProbeRing: lat_ns") < 0) {
        release(&self->at);
        return -1;
    }
    if (sim_len(&self->lat) == 0) {
        release(&self->at); release(&self->lat);
        PyErr_SetString(PyExc_ValueError, "ProbeRing: empty sample arrays");
        return -1;
    }
    Py_INCREF(at); Py_XSETREF(self->at_obj, at);
    Py_INCREF(lat); Py_XSETREF(self->lat_obj, lat);
    self->n_driven = n_driven;
    self->dt_ns = dt_ns;
    for (int i = 0; i < PROBE_RING; i++) {
        self->step_of[i] = -1;
        self->pub_ns[i] = self->answers[i] = 0;
    }
    self->samples = 0;
    self->first_step = self->last_step = -1;
    self->first_wall_ns = self->last_wall_ns = 0;
    return 0;
}

static PyObject *Probe_published(ProbeRingObject *self, PyObject *args)
{
    long long step, now;
    if (!PyArg_ParseTuple(args, "LL", &step, &now)) { return NULL; }
    probe_published(self, step, now);
    Py_RETURN_NONE;
}

static PyObject *Probe_answered(ProbeRingObject *self, PyObject *args)
{
    long long stamp, now;
    if (!PyArg_ParseTuple(args, "LL", &stamp, &now)) { return NULL; }
    probe_answered(self, stamp, now);
    Py_RETURN_NONE;
}

static PyObject *ring_tuple(const long long *x)
{
    PyObject *t = PyTuple_New(PROBE_RING);
    if (t == NULL) { return NULL; }
    for (int i = 0; i < PROBE_RING; i++) {
        PyObject *v = PyLong_FromLongLong(x[i]);
        if (v == NULL) { Py_DECREF(t); return NULL; }
        PyTuple_SET_ITEM(t, i, v);
    }
    return t;
}

static PyObject *Probe_ring(ProbeRingObject *self, PyObject *Py_UNUSED(ignored))
{
    PyObject *a = ring_tuple(self->step_of), *b = a ? ring_tuple(self->pub_ns) : NULL;
    PyObject *c = b ? ring_tuple(self->answers) : NULL;
    PyObject *r = c ? PyTuple_Pack(3, a, b, c) : NULL;
    Py_XDECREF(a); Py_XDECREF(b); Py_XDECREF(c);
    return r;
}

#define GETTER(name, expr) \
    static PyObject *Probe_get_##name(ProbeRingObject *self, void *c) { return expr; }
GETTER(samples, PyLong_FromLongLong(self->samples))
GETTER(first_step, PyLong_FromLongLong(self->first_step))
GETTER(first_wall_ns, PyLong_FromLongLong(self->first_wall_ns))
GETTER(last_step, PyLong_FromLongLong(self->last_step))
GETTER(last_wall_ns, PyLong_FromLongLong(self->last_wall_ns))
GETTER(n_driven, PyLong_FromLongLong(self->n_driven))
GETTER(dt_ns, PyLong_FromLongLong(self->dt_ns))
GETTER(at_ns, Py_NewRef(self->at_obj))
GETTER(lat_ns, Py_NewRef(self->lat_obj))
#undef GETTER

static int Probe_traverse(ProbeRingObject *self, visitproc visit, void *arg)
{
    Py_VISIT(self->at_obj); Py_VISIT(self->lat_obj);
    return 0;
}

static int Probe_clear(ProbeRingObject *self)
{
    release(&self->at); release(&self->lat);
    Py_CLEAR(self->at_obj); Py_CLEAR(self->lat_obj);
    return 0;
}

static void Probe_dealloc(ProbeRingObject *self)
{
    PyObject_GC_UnTrack(self);
    Probe_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Probe_methods[] = {
    {"published", (PyCFunction)Probe_published, METH_VARARGS,
     "published(step, now_ns): step was published at now_ns (a re-send keeps the first)"},
    {"answered", (PyCFunction)Probe_answered, METH_VARARGS,
     "answered(stamp_ns, now_ns): a command stamped stamp_ns arrived at now_ns"},
    {"ring", (PyCFunction)Probe_ring, METH_NOARGS, "(step_of, pub_ns, answers), the rings"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Probe_getset[] = {
    {"samples", (getter)Probe_get_samples, NULL, "latency samples taken", NULL},
    {"first_step", (getter)Probe_get_first_step, NULL, "first step published", NULL},
    {"first_wall_ns", (getter)Probe_get_first_wall_ns, NULL, "its time", NULL},
    {"last_step", (getter)Probe_get_last_step, NULL, "last step published", NULL},
    {"last_wall_ns", (getter)Probe_get_last_wall_ns, NULL, "its time", NULL},
    {"n_driven", (getter)Probe_get_n_driven, NULL, "answers per step", NULL},
    {"dt_ns", (getter)Probe_get_dt_ns, NULL, "the step [ns]", NULL},
    {"at_ns", (getter)Probe_get_at_ns, NULL, "the samples' publish times", NULL},
    {"lat_ns", (getter)Probe_get_lat_ns, NULL, "the samples' latencies", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

PyTypeObject ProbeRingType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_sim._simloop.ProbeRing",
    .tp_basicsize = sizeof(ProbeRingObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_BASETYPE,
    .tp_doc = "ProbeRing(n_driven, dt_ns, at_ns, lat_ns): probe.ProbeRing in C.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Probe_init,
    .tp_dealloc = (destructor)Probe_dealloc,
    .tp_traverse = (traverseproc)Probe_traverse,
    .tp_clear = (inquiry)Probe_clear,
    .tp_methods = Probe_methods,
    .tp_getset = Probe_getset,
};
