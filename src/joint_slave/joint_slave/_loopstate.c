/*
 * The compiled twins of setpoints.SetpointBuffer and loop_state.LoopState (see
 * _loopstate.h). Their Python classes are the reference: test_loop_state.py runs both
 * through the same operations and compares them after each one.
 */
#include "_loopstate.h"

#include <limits.h>
#include <stddef.h>
#include <structmember.h>

/* ------------------------------- SetpointBuffer ------------------------------------- */

static long long expires(const Sp *sp) /* Setpoint.expires_ns, saturated at int64 */
{
    long long e;
    if (__builtin_add_overflow(sp->stamp, sp->valid_for, &e)) {
        return sp->valid_for > 0 ? LLONG_MAX : LLONG_MIN;
    }
    return e;
}

/* sp's fields, through the fields function given at construction: 0, or -1 with an
 * exception. */
static int fields_of(SetpointBufferObject *self, PyObject *setpoint, Sp *sp)
{
    PyObject *t = PyObject_CallOneArg(self->fields, setpoint);
    if (t == NULL) { return -1; }
    if (!PyTuple_Check(t) || PyTuple_GET_SIZE(t) != 6) {
        Py_DECREF(t);
        PyErr_SetString(PyExc_TypeError, "fields(setpoint) must return six values");
        return -1;
    }
    sp->stamp = PyLong_AsLongLong(PyTuple_GET_ITEM(t, 0));
    sp->position = PyFloat_AsDouble(PyTuple_GET_ITEM(t, 1));
    sp->velocity = PyFloat_AsDouble(PyTuple_GET_ITEM(t, 2));
    sp->acceleration = PyFloat_AsDouble(PyTuple_GET_ITEM(t, 3));
    sp->feedforward = PyFloat_AsDouble(PyTuple_GET_ITEM(t, 4));
    sp->valid_for = PyLong_AsLongLong(PyTuple_GET_ITEM(t, 5));
    Py_DECREF(t);
    return PyErr_Occurred() ? -1 : 0;
}

static int is_stale(const SetpointBufferObject *self, const Sp *sp, long long last)
{
    return self->n > 0 && sp->stamp < self->sp[self->n - 1].stamp && expires(sp) <= last;
}

/* The Setpoint object of item i (made now if it was filed from bytes): a new reference. */
static PyObject *object_at(SetpointBufferObject *self, int i)
{
    if (self->obj[i] == NULL) {
        const Sp *sp = &self->sp[i];
        self->obj[i] = PyObject_CallFunction(self->make, "LddddL", sp->stamp, sp->position,
                                             sp->velocity, sp->acceleration, sp->feedforward,
                                             sp->valid_for);
        if (self->obj[i] == NULL) { return NULL; }
    }
    Py_INCREF(self->obj[i]);
    return self->obj[i];
}

void setpoint_buffer_replace(SetpointBufferObject *self, const Sp *sps, int n)
{
    PyObject *obj[MAX_SETPOINTS];
    for (int i = 0; i < n; ++i) {
        obj[i] = NULL;
        for (int j = 0; j < self->n; ++j) {
            if (self->sp[j].stamp == sps[i].stamp && self->obj[j] != NULL) {
                obj[i] = self->obj[j];
                Py_INCREF(obj[i]);
                break;
            }
        }
    }
    for (int j = 0; j < self->n; ++j) { Py_CLEAR(self->obj[j]); }
    memcpy(self->sp, sps, (size_t)n * sizeof(Sp));
    memcpy(self->obj, obj, (size_t)n * sizeof(PyObject *));
    self->n = n;
}

static int SetpointBuffer_init(SetpointBufferObject *self, PyObject *args, PyObject *kwargs)
{
    static char *names[] = {"keep", "make", "fields", NULL};
    int keep;
    PyObject *make, *fields;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "iOO", names, &keep, &make, &fields)) {
        return -1;
    }
    if (keep < 1 || keep >= MAX_SETPOINTS) {
        PyErr_Format(PyExc_ValueError, "keep must be 1 to %d", MAX_SETPOINTS - 1);
        return -1;
    }
    for (int j = 0; j < self->n; ++j) { Py_CLEAR(self->obj[j]); }
    self->n = 0;
    self->keep = keep;
    Py_INCREF(make);
    Py_XSETREF(self->make, make);
    Py_INCREF(fields);
    Py_XSETREF(self->fields, fields);
    return 0;
}

static PyObject *SetpointBuffer_offer(SetpointBufferObject *self, PyObject *args)
{
    PyObject *setpoint;
    long long last;
    if (!PyArg_ParseTuple(args, "OL", &setpoint, &last)) { return NULL; }
    Sp sp;
    if (fields_of(self, setpoint, &sp) < 0) { return NULL; }
    if (is_stale(self, &sp, last)) { Py_RETURN_FALSE; }
    for (int j = 0; j < self->n; ++j) {
        if (self->sp[j].stamp == sp.stamp) { Py_RETURN_FALSE; }
    }
    int i = self->n;
    while (i && self->sp[i - 1].stamp > sp.stamp) {
        self->sp[i] = self->sp[i - 1];
        self->obj[i] = self->obj[i - 1];
        --i;
    }
    self->sp[i] = sp;
    Py_INCREF(setpoint);
    self->obj[i] = setpoint;
    int n = self->n + 1;
    if (n > self->keep) { /* del items[:-keep] */
        int drop = n - self->keep;
        for (int j = 0; j < drop; ++j) { Py_CLEAR(self->obj[j]); }
        memmove(self->sp, self->sp + drop, (size_t)self->keep * sizeof(Sp));
        memmove(self->obj, self->obj + drop, (size_t)self->keep * sizeof(PyObject *));
        n = self->keep;
    }
    self->n = n;
    Py_RETURN_TRUE;
}

static PyObject *SetpointBuffer_is_stale(SetpointBufferObject *self, PyObject *args)
{
    PyObject *setpoint;
    long long last;
    if (!PyArg_ParseTuple(args, "OL", &setpoint, &last)) { return NULL; }
    Sp sp;
    if (fields_of(self, setpoint, &sp) < 0) { return NULL; }
    return PyBool_FromLong(is_stale(self, &sp, last));
}

static PyObject *SetpointBuffer_at(SetpointBufferObject *self, PyObject *arg)
{
    long long t = PyLong_AsLongLong(arg);
    if (t == -1 && PyErr_Occurred()) { return NULL; }
    for (int i = self->n - 1; i >= 0; --i) {
        if (self->sp[i].stamp <= t) { return object_at(self, i); }
    }
    Py_RETURN_NONE;
}

static PyObject *SetpointBuffer_drop_after(SetpointBufferObject *self, PyObject *arg)
{
    long long t = PyLong_AsLongLong(arg);
    if (t == -1 && PyErr_Occurred()) { return NULL; }
    int kept = 0;
    for (int i = 0; i < self->n; ++i) {
        if (self->sp[i].stamp <= t) {
            self->sp[kept] = self->sp[i];
            self->obj[kept++] = self->obj[i];
        } else {
            Py_CLEAR(self->obj[i]);
        }
    }
    self->n = kept;
    Py_RETURN_NONE;
}

static PyObject *SetpointBuffer_get_items(SetpointBufferObject *self, void *closure)
{
    PyObject *list = PyList_New(self->n);
    for (int i = 0; list != NULL && i < self->n; ++i) {
        PyObject *sp = object_at(self, i);
        if (sp == NULL) { Py_CLEAR(list); break; }
        PyList_SET_ITEM(list, i, sp);
    }
    return list;
}

static Py_ssize_t SetpointBuffer_len(SetpointBufferObject *self)
{
    return self->n;
}

static int SetpointBuffer_traverse(SetpointBufferObject *self, visitproc visit, void *arg)
{
    for (int i = 0; i < self->n; ++i) { Py_VISIT(self->obj[i]); }
    Py_VISIT(self->make);
    Py_VISIT(self->fields);
    return 0;
}

static int SetpointBuffer_clear(SetpointBufferObject *self)
{
    for (int i = 0; i < self->n; ++i) { Py_CLEAR(self->obj[i]); }
    Py_CLEAR(self->make);
    Py_CLEAR(self->fields);
    return 0;
}

static void SetpointBuffer_dealloc(SetpointBufferObject *self)
{
    PyObject_GC_UnTrack(self);
    SetpointBuffer_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef SetpointBuffer_methods[] = {
    {"offer", (PyCFunction)SetpointBuffer_offer, METH_VARARGS,
     "offer(sp, last_tick_ns): file sp; False if it is stale or already kept."},
    {"is_stale", (PyCFunction)SetpointBuffer_is_stale, METH_VARARGS,
     "is_stale(sp, last_tick_ns): sp is older than the newest kept and its interval is over."},
    {"drop_after", (PyCFunction)SetpointBuffer_drop_after, METH_O,
     "drop_after(t_ns): forget the set-points stamped after t_ns."},
    {"at", (PyCFunction)SetpointBuffer_at, METH_O,
     "at(t_ns): the newest set-point stamped at or before t_ns, or None."},
    {NULL, NULL, 0, NULL},
};

static PyMemberDef SetpointBuffer_members[] = {
    {"keep", T_INT, offsetof(SetpointBufferObject, keep), READONLY, "set-points kept"},
    {NULL, 0, 0, 0, NULL},
};

static PyGetSetDef SetpointBuffer_getset[] = {
    {"items", (getter)SetpointBuffer_get_items, NULL, "the set-points kept, oldest first",
     NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PySequenceMethods SetpointBuffer_sequence = {
    .sq_length = (lenfunc)SetpointBuffer_len,
};

PyTypeObject SetpointBufferType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "joint_slave._fasttick.SetpointBuffer",
    .tp_basicsize = sizeof(SetpointBufferObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "SetpointBuffer(keep, make, fields): setpoints.SetpointBuffer, typed.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)SetpointBuffer_init,
    .tp_dealloc = (destructor)SetpointBuffer_dealloc,
    .tp_traverse = (traverseproc)SetpointBuffer_traverse,
    .tp_clear = (inquiry)SetpointBuffer_clear,
    .tp_methods = SetpointBuffer_methods,
    .tp_members = SetpointBuffer_members,
    .tp_getset = SetpointBuffer_getset,
    .tp_as_sequence = &SetpointBuffer_sequence,
};

/* --------------------------------- LoopState ---------------------------------------- */

static int LoopState_init(LoopStateObject *self, PyObject *args, PyObject *kwargs)
{
    static char *names[] = {"setpoints", "lockstep", "now", NULL};
    PyObject *setpoints;
    int lockstep;
    double now;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "O!pd", names, &SetpointBufferType,
                                     &setpoints, &lockstep, &now)) {
        return -1;
    }
    Py_INCREF(setpoints);
    Py_XSETREF(self->setpoints, (SetpointBufferObject *)setpoints);
    self->energised = 1;
    self->latched = 0;
    Py_XSETREF(self->latch_reason, PyUnicode_FromString(""));
    if (self->latch_reason == NULL) { return -1; }
    Py_CLEAR(self->hold_position);
    Py_CLEAR(self->brake_position);
    self->lockstep = (char)lockstep;
    self->last_stamp = -1;
    Py_CLEAR(self->last_command);
    self->sensor_lost = self->master_lost = 0;
    self->state_readers = 0;
    self->woken_by_setpoints = 1;
    Py_CLEAR(self->waiting_since);
    self->last_reading_wall = now;
    self->ticks = self->saturated_ticks = 0;
    self->tick_in_c = 0;
    return 0;
}

static int LoopState_traverse(LoopStateObject *self, visitproc visit, void *arg)
{
    Py_VISIT(self->latch_reason); Py_VISIT(self->hold_position); Py_VISIT(self->brake_position);
    Py_VISIT(self->setpoints); Py_VISIT(self->last_command); Py_VISIT(self->waiting_since);
    return 0;
}

static int LoopState_clear(LoopStateObject *self)
{
    Py_CLEAR(self->latch_reason); Py_CLEAR(self->hold_position); Py_CLEAR(self->brake_position);
    Py_CLEAR(self->setpoints); Py_CLEAR(self->last_command); Py_CLEAR(self->waiting_since);
    return 0;
}

static void LoopState_dealloc(LoopStateObject *self)
{
    PyObject_GC_UnTrack(self);
    LoopState_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

#define M(name, type, flags) {#name, type, offsetof(LoopStateObject, name), flags, NULL}
static PyMemberDef LoopState_members[] = {
    M(energised, T_BOOL, 0), M(latched, T_BOOL, 0), M(latch_reason, T_OBJECT, 0),
    M(hold_position, T_OBJECT, 0), M(brake_position, T_OBJECT, 0),
    M(setpoints, T_OBJECT, READONLY), M(lockstep, T_BOOL, READONLY),
    M(last_stamp, T_LONGLONG, 0), M(last_command, T_OBJECT, 0), M(sensor_lost, T_BOOL, 0),
    M(master_lost, T_BOOL, 0), M(state_readers, T_INT, 0), M(woken_by_setpoints, T_BOOL, 0),
    M(waiting_since, T_OBJECT, 0), M(last_reading_wall, T_DOUBLE, 0),
    M(ticks, T_LONGLONG, 0), M(saturated_ticks, T_LONGLONG, 0), M(tick_in_c, T_BOOL, 0),
    {NULL, 0, 0, 0, NULL},
};
#undef M

PyTypeObject LoopStateType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "joint_slave._fasttick.LoopState",
    .tp_basicsize = sizeof(LoopStateObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "LoopState(setpoints, lockstep, now): loop_state.LoopState, typed.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)LoopState_init,
    .tp_dealloc = (destructor)LoopState_dealloc,
    .tp_traverse = (traverseproc)LoopState_traverse,
    .tp_clear = (inquiry)LoopState_clear,
    .tp_members = LoopState_members,
};
