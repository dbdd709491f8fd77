/*
 * StepBarrier in C: lockstep.StepBarrier's API and behaviour (that class is the reference;
 * test_sim_state.py compares both on random and boundary sequences). The efforts live in a
 * float64 array handed in at construction; the answered and expected joints are bit sets.
 */
#include "_simstate.h"

Py_ssize_t barrier_index(StepBarrierObject *b, PyObject *joint)
{
    for (Py_ssize_t i = 0; i < b->n; i++) {
        PyObject *name = PyTuple_GET_ITEM(b->joints, i);
        if (name == joint) { return i; }
        int eq = PyUnicode_Check(joint) && PyUnicode_Compare(name, joint) == 0;
        if (PyErr_Occurred()) { PyErr_Clear(); }
        if (eq) { return i; }
    }
    return -1;
}

static int Barrier_init(StepBarrierObject *self, PyObject *args, PyObject *kwargs)
{
    static char *kwlist[] = {"joints", "all_joints", "efforts", "copy", NULL};
    PyObject *joints, *all_joints, *efforts, *copy;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "OOOO", kwlist, &joints, &all_joints,
                                     &efforts, &copy)) {
        return -1;
    }
    PyObject *j = PySequence_Tuple(joints), *all = j ? PySequence_Tuple(all_joints) : NULL;
    if (all == NULL) { Py_XDECREF(j); return -1; }
    Py_ssize_t n = PyTuple_GET_SIZE(j), n_all = PyTuple_GET_SIZE(all);
    int r = -1;
    if (n > SIM_MAX_JOINTS || n_all > SIM_MAX_JOINTS || !PyCallable_Check(copy)) {
        PyErr_SetString(PyExc_ValueError, "StepBarrier: at most 64 joints, and a callable copy");
        goto done;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        Py_ssize_t slot = PySequence_Index(all, PyTuple_GET_ITEM(j, i));
        if (slot < 0 || !PyUnicode_Check(PyTuple_GET_ITEM(j, i))) {
            if (!PyErr_Occurred()) { PyErr_SetString(PyExc_ValueError, "StepBarrier: joints"); }
            goto done;
        }
        self->slot[i] = slot;
    }
    release(&self->efforts);
    if (sim_hold(efforts, &self->efforts, "d", n_all, 1, "StepBarrier: efforts") < 0) {
        goto done;
    }
    Py_INCREF(efforts); Py_XSETREF(self->efforts_obj, efforts);
    Py_INCREF(copy); Py_XSETREF(self->copy, copy);
    Py_INCREF(j); Py_XSETREF(self->joints, j);
    self->n = n;
    self->expected = n == 64 ? ~0ULL : (1ULL << n) - 1;
    self->ignored = 0;
    barrier_open(self, 0);
    r = 0;
done:
    Py_DECREF(j); Py_DECREF(all);
    return r;
}

static PyObject *Barrier_open(StepBarrierObject *self, PyObject *arg)
{
    long long stamp = PyLong_AsLongLong(arg);
    if (stamp == -1 && PyErr_Occurred()) { return NULL; }
    barrier_open(self, stamp);
    Py_RETURN_NONE;
}

static PyObject *Barrier_offer(StepBarrierObject *self, PyObject *args)
{
    PyObject *joint;
    long long stamp;
    double effort;
    if (!PyArg_ParseTuple(args, "OLd", &joint, &stamp, &effort)) { return NULL; }
    Py_ssize_t i = barrier_index(self, joint);
    if (stamp != self->stamp_ns || i < 0 || (self->have >> i & 1)) {
        self->ignored++;
        Py_RETURN_FALSE;
    }
    sim_d(&self->efforts)[self->slot[i]] = effort;
    self->have |= 1ULL << i;
    return PyBool_FromLong(barrier_complete(self));
}

static PyObject *Barrier_exclude(StepBarrierObject *self, PyObject *joint)
{
    Py_ssize_t i = barrier_index(self, joint);
    if (i >= 0) { self->expected &= ~(1ULL << i); }
    return PyBool_FromLong(barrier_complete(self));
}

static PyObject *Barrier_include(StepBarrierObject *self, PyObject *joint)
{
    Py_ssize_t i = barrier_index(self, joint);
    if (i >= 0) { self->expected |= 1ULL << i; }
    Py_RETURN_NONE;
}

static PyObject *Barrier_efforts(StepBarrierObject *self, PyObject *Py_UNUSED(ignored))
{
    return PyObject_CallNoArgs(self->copy);
}

/* The joints of bit set `bits`, in the order of `joints`, as a tuple or a frozenset. */
static PyObject *names_of(StepBarrierObject *self, unsigned long long bits, int as_set)
{
    PyObject *out = PyList_New(0);
    if (out == NULL) { return NULL; }
    for (Py_ssize_t i = 0; i < self->n; i++) {
        if ((bits >> i & 1) && PyList_Append(out, PyTuple_GET_ITEM(self->joints, i)) < 0) {
            Py_DECREF(out);
            return NULL;
        }
    }
    PyObject *r = as_set ? PyFrozenSet_New(out) : PyList_AsTuple(out);
    Py_DECREF(out);
    return r;
}

static PyObject *Barrier_get_expected(StepBarrierObject *self, void *c)
{
    return names_of(self, self->expected, 1);
}

static PyObject *Barrier_get_have(StepBarrierObject *self, void *c)
{
    return names_of(self, self->have, 1);
}

static PyObject *Barrier_get_missing(StepBarrierObject *self, void *c)
{
    return names_of(self, self->expected & ~self->have, 0);
}

static PyObject *Barrier_get_answered(StepBarrierObject *self, void *c)
{
    return PyLong_FromLong(__builtin_popcountll(self->have));
}

static PyObject *Barrier_get_complete(StepBarrierObject *self, void *c)
{
    return PyBool_FromLong(barrier_complete(self));
}

static PyObject *Barrier_get_stamp(StepBarrierObject *self, void *c)
{
    return PyLong_FromLongLong(self->stamp_ns);
}

static PyObject *Barrier_get_ignored(StepBarrierObject *self, void *c)
{
    return PyLong_FromLongLong(self->ignored);
}

static PyObject *Barrier_get_joints(StepBarrierObject *self, void *c)
{
    return Py_NewRef(self->joints);
}

static int Barrier_traverse(StepBarrierObject *self, visitproc visit, void *arg)
{
    Py_VISIT(self->joints); Py_VISIT(self->efforts_obj); Py_VISIT(self->copy);
    return 0;
}

static int Barrier_clear(StepBarrierObject *self)
{
    release(&self->efforts);
    Py_CLEAR(self->joints); Py_CLEAR(self->efforts_obj); Py_CLEAR(self->copy);
    return 0;
}

static void Barrier_dealloc(StepBarrierObject *self)
{
    PyObject_GC_UnTrack(self);
    Barrier_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Barrier_methods[] = {
    {"open", (PyCFunction)Barrier_open, METH_O, "start collecting for the step at stamp_ns"},
    {"offer", (PyCFunction)Barrier_offer, METH_VARARGS,
     "offer(joint, stamp_ns, effort_nm): record one answer; True when the step is complete"},
    {"exclude", (PyCFunction)Barrier_exclude, METH_O,
     "stop waiting for joint; True if the step is now complete"},
    {"include", (PyCFunction)Barrier_include, METH_O, "wait for joint again"},
    {"efforts", (PyCFunction)Barrier_efforts, METH_NOARGS, "a copy of the efforts"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Barrier_getset[] = {
    {"joints", (getter)Barrier_get_joints, NULL, "the joints a step waits for", NULL},
    {"expected", (getter)Barrier_get_expected, NULL, "joints waited for", NULL},
    {"have", (getter)Barrier_get_have, NULL, "joints that answered this step", NULL},
    {"missing", (getter)Barrier_get_missing, NULL, "expected joints not answered", NULL},
    {"answered", (getter)Barrier_get_answered, NULL, "how many answered", NULL},
    {"complete", (getter)Barrier_get_complete, NULL, "every expected joint answered", NULL},
    {"stamp_ns", (getter)Barrier_get_stamp, NULL, "the open step's stamp", NULL},
    {"ignored", (getter)Barrier_get_ignored, NULL, "answers ignored", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

PyTypeObject StepBarrierType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_sim._simloop.StepBarrier",
    .tp_basicsize = sizeof(StepBarrierObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_BASETYPE,
    .tp_doc = "StepBarrier(joints, all_joints, efforts, copy): lockstep.StepBarrier in C.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Barrier_init,
    .tp_dealloc = (destructor)Barrier_dealloc,
    .tp_traverse = (traverseproc)Barrier_traverse,
    .tp_clear = (inquiry)Barrier_clear,
    .tp_methods = Barrier_methods,
    .tp_getset = Barrier_getset,
};
