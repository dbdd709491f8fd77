/*
 * CommandLayout in C: command_layout.CommandLayout's API and behaviour (that class is the
 * reference; test_sim_state.py compares both): the layout of one joint's effort commands
 * that the effort gate reads in place, learnt from the joint's reader by the Python path.
 */
#include "_simstate.h"

#include <string.h>

static void forget(CommandLayoutObject *self)
{
    Py_XSETREF(self->segments, PyTuple_New(0));
    self->length = -1;
    self->effort_at = -1;
}

static int Layout_init(CommandLayoutObject *self, PyObject *args, PyObject *kwargs)
{
    static char *kwlist[] = {NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "", kwlist)) { return -1; }
    forget(self);
    return self->segments ? 0 : -1;
}

static PyObject *Layout_learn(CommandLayoutObject *self, PyObject *args)
{
    Py_ssize_t length, at;
    PyObject *segments;
    if (!PyArg_ParseTuple(args, "nO!n", &length, &PyTuple_Type, &segments, &at)) {
        return NULL;
    }
    if (length < 12 || at < 12 || at + 8 > length) { /* no place for a stamp and an effort */
        forget(self);
        Py_RETURN_FALSE;
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(segments); i++) {
        PyObject *seg = PyTuple_GET_ITEM(segments, i);
        if (!PyTuple_Check(seg) || PyTuple_GET_SIZE(seg) != 3
                || !PyLong_Check(PyTuple_GET_ITEM(seg, 0))
                || !PyBytes_Check(PyTuple_GET_ITEM(seg, 2))) {
            PyErr_SetString(PyExc_TypeError, "CommandLayout.learn: segments of (start, end, bytes)");
            return NULL;
        }
        Py_ssize_t start = PyLong_AsSsize_t(PyTuple_GET_ITEM(seg, 0));
        if (start == -1 && PyErr_Occurred()) { return NULL; }
        if (start < 0 || start + PyBytes_GET_SIZE(PyTuple_GET_ITEM(seg, 2)) > length) {
            forget(self);
            Py_RETURN_FALSE;
        }
    }
    Py_INCREF(segments);
    Py_XSETREF(self->segments, segments);
    self->length = length;
    self->effort_at = at;
    Py_RETURN_TRUE;
}

static PyObject *Layout_forget(CommandLayoutObject *self, PyObject *Py_UNUSED(ignored))
{
    forget(self);
    if (self->segments == NULL) { return NULL; }
    Py_RETURN_NONE;
}

static PyObject *Layout_effort_at(CommandLayoutObject *self, PyObject *raw)
{
    if (!PyBytes_Check(raw)) { return PyLong_FromLong(-1); }
    return PyLong_FromSsize_t(layout_effort_at(self, (const unsigned char *)PyBytes_AS_STRING(raw),
                                               PyBytes_GET_SIZE(raw)));
}

static PyObject *Layout_get_length(CommandLayoutObject *self, void *c)
{
    return PyLong_FromSsize_t(self->length);
}

static PyObject *Layout_get_segments(CommandLayoutObject *self, void *c)
{
    return Py_NewRef(self->segments);
}

static int Layout_traverse(CommandLayoutObject *self, visitproc visit, void *arg)
{
    Py_VISIT(self->segments);
    return 0;
}

static int Layout_clear(CommandLayoutObject *self)
{
    Py_CLEAR(self->segments);
    return 0;
}

static void Layout_dealloc(CommandLayoutObject *self)
{
    PyObject_GC_UnTrack(self);
    Layout_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Layout_methods[] = {
    {"learn", (PyCFunction)Layout_learn, METH_VARARGS,
     "learn(length, segments, effort_at) -> bool: the layout to read in place"},
    {"forget", (PyCFunction)Layout_forget, METH_NOARGS, "no layout known"},
    {"effort_at", (PyCFunction)Layout_effort_at, METH_O,
     "effort_at(raw) -> the effort's offset if raw has the layout, else -1"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Layout_getset[] = {
    {"length", (getter)Layout_get_length, NULL, "the layout's length, -1 if none", NULL},
    {"segments", (getter)Layout_get_segments, NULL, "its skeleton", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

PyTypeObject CommandLayoutType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_sim._simloop.CommandLayout",
    .tp_basicsize = sizeof(CommandLayoutObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_BASETYPE,
    .tp_doc = "CommandLayout(): command_layout.CommandLayout in C.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Layout_init,
    .tp_dealloc = (destructor)Layout_dealloc,
    .tp_traverse = (traverseproc)Layout_traverse,
    .tp_clear = (inquiry)Layout_clear,
    .tp_methods = Layout_methods,
    .tp_getset = Layout_getset,
};
