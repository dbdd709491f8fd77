/*
 * StepCounter in C: step_counter.StepCounter's API (that class is the reference): the sim's
 * step number, which the node and the nominal step both advance.
 */
#include "_simstate.h"

#include <structmember.h>

static int Counter_init(StepCounterObject *self, PyObject *args, PyObject *kwargs)
{
    static char *kwlist[] = {"dt_ns", NULL};
    long long dt_ns;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "L", kwlist, &dt_ns)) { return -1; }
    if (dt_ns <= 0) {
        PyErr_SetString(PyExc_ValueError, "StepCounter: dt_ns > 0");
        return -1;
    }
    self->dt_ns = dt_ns;
    self->step = 0;
    return 0;
}

static PyObject *Counter_advance(StepCounterObject *self, PyObject *Py_UNUSED(ignored))
{
    self->step++;
    Py_RETURN_NONE;
}

static PyObject *Counter_get_stamp(StepCounterObject *self, void *c)
{
    return PyLong_FromLongLong(self->step * self->dt_ns);
}

static PyMemberDef Counter_members[] = {
    {"step", T_LONGLONG, offsetof(StepCounterObject, step), 0, "the current step"},
    {"dt_ns", T_LONGLONG, offsetof(StepCounterObject, dt_ns), READONLY, "the step [ns]"},
    {NULL, 0, 0, 0, NULL},
};

static PyMethodDef Counter_methods[] = {
    {"advance", (PyCFunction)Counter_advance, METH_NOARGS, "one step on"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Counter_getset[] = {
    {"stamp_ns", (getter)Counter_get_stamp, NULL, "sim time of the current step [ns]", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

PyTypeObject StepCounterType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_sim._simloop.StepCounter",
    .tp_basicsize = sizeof(StepCounterObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "StepCounter(dt_ns): step_counter.StepCounter in C.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Counter_init,
    .tp_members = Counter_members,
    .tp_methods = Counter_methods,
    .tp_getset = Counter_getset,
};
