/*
 * The sim's effort-command callback in C for the case that runs N times per step: an
 * answer that is valid, of the known layout, and the first of its joint to the open step.
 * See effort_gate.py for what it is and how it is tested.
 *
 * The reference is Python: SimNode._on_command_raw -> effort_command_from_entry ->
 * SimNode._on_command. The gate works on the typed state the Python path uses too (the
 * joint's CommandLayout, the ProbeRing, the StepBarrier; the newest-command arrays as held
 * buffers) and calls back only what it was handed: the Python callback for every other
 * case, the step when its answer completes one, the re-send schedule's progressed. It
 * first decides, changing nothing, whether the message is its case; then it makes the
 * Python path's changes in its order.
 */
#include "_simstate.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

typedef struct {
    PyObject_HEAD
    CommandLayoutObject *layout;
    ProbeRingObject *probe;
    StepBarrierObject *barrier; /* NULL in real time */
    StepCounterObject *counter; /* the sim's step: no answer is stamped after it */
    PyObject *fallback;    /* the Python callback, bytes -> None */
    PyObject *on_complete; /* () -> None: the step, with the barrier's efforts */
    PyObject *progressed;  /* ResendBackoff.progressed, (now_s) -> None */
    PyObject *latest_obj, *stamp_obj;
    Buf latest, stamp;     /* float64 and int64 arrays: the newest commands */
    Py_ssize_t slot;       /* the joint's index in the joint table */
    Py_ssize_t index;      /* and in the barrier's joints */
    long long taken, fallbacks, stepped;
} EffortGate;

static SimTypes types; /* bind() */

static uint32_t read_u32(const unsigned char *p, int little)
{
    return little ? (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16
                        | (uint32_t)p[3] << 24
                  : (uint32_t)p[3] | (uint32_t)p[2] << 8 | (uint32_t)p[1] << 16
                        | (uint32_t)p[0] << 24;
}

static double read_f64(const unsigned char *p, int little)
{
    unsigned char b[8];
    for (int i = 0; i < 8; ++i) { b[i] = little ? p[i] : p[7 - i]; }
    double d;
    memcpy(&d, b, 8); /* x86-64 and every ROS 2 tier-1 target are little-endian */
    return d;
}

static PyObject *hand_over(EffortGate *self, PyObject *raw)
{
    self->fallbacks++;
    return PyObject_CallOneArg(self->fallback, raw);
}

static PyObject *EffortGate_call(EffortGate *self, PyObject *args, PyObject *kwargs)
{
    PyObject *raw;
    if (!PyArg_ParseTuple(args, "O", &raw)) { return NULL; }
    if (kwargs != NULL && PyDict_GET_SIZE(kwargs)) {
        PyErr_SetString(PyExc_TypeError, "EffortGate takes the message only");
        return NULL;
    }
    if (!PyBytes_Check(raw)) { return hand_over(self, raw); }
    const unsigned char *buf = (const unsigned char *)PyBytes_AS_STRING(raw);
    Py_ssize_t len = PyBytes_GET_SIZE(raw);

    /* --- decide, changing nothing --- */
    Py_ssize_t at = layout_effort_at(self->layout, buf, len);
    if (at < 0) { return hand_over(self, raw); }
    int little = buf[1] == 1;
    int32_t sec = (int32_t)read_u32(buf + 4, little);
    long long t = (long long)sec * 1000000000LL + (long long)read_u32(buf + 8, little);
    double effort = read_f64(buf + at, little);
    if (t < 0 || !isfinite(effort)) { return hand_over(self, raw); }
    if (t > self->counter->step * self->counter->dt_ns) {
        return hand_over(self, raw); /* a step not published yet: Python rejects it */
    }
    StepBarrierObject *b = self->barrier;
    unsigned long long bit = b ? 1ULL << self->index : 0;
    if (b && (t != b->stamp_ns || (b->have & bit))) {
        return hand_over(self, raw); /* ignored or a second answer: Python's (counted) */
    }

    /* --- the Python path's changes, in its order --- */
    probe_answered(self->probe, t, sim_monotonic_ns());
    sim_d(&self->latest)[self->slot] = effort;
    sim_q(&self->stamp)[self->slot] = t;
    self->taken++;
    if (b == NULL) { Py_RETURN_NONE; }
    sim_d(&b->efforts)[self->slot] = effort;
    b->have |= bit;
    PyObject *r;
    if (barrier_complete(b)) { /* SimNode._advance(barrier.efforts()): the step */
        r = PyObject_CallNoArgs(self->on_complete);
        self->stepped += r != NULL;
    } else { /* time.monotonic() */
        long long now = sim_monotonic_ns();
        PyObject *s = PyFloat_FromDouble((double)(now / 1000000000LL)
                                         + (double)(now % 1000000000LL) * 1e-9);
        r = s ? PyObject_CallOneArg(self->progressed, s) : NULL;
        Py_XDECREF(s);
    }
    if (r == NULL) { return NULL; }
    Py_DECREF(r);
    Py_RETURN_NONE;
}

static int EffortGate_init(EffortGate *self, PyObject *args, PyObject *kwargs)
{
    static char *kwlist[] = {"layout", "slot", "fallback", "latest", "latest_stamp", "probe",
                             "barrier", "on_complete", "progressed", "counter", NULL};
    PyObject *layout, *fallback, *latest, *stamp, *probe, *barrier, *on_complete, *progressed;
    PyObject *counter;
    Py_ssize_t slot;
    if (!sim_bound(&types, "EffortGate")) { return -1; }
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "O!nOOOO!OOOO!", kwlist, types.layout,
                                     &layout, &slot, &fallback, &latest, &stamp, types.probe,
                                     &probe, &barrier, &on_complete, &progressed,
                                     types.counter, &counter)) {
        return -1;
    }
    if (barrier != Py_None && !PyObject_TypeCheck(barrier, types.barrier)) {
        PyErr_SetString(PyExc_TypeError, "EffortGate: barrier is a _simloop.StepBarrier or None");
        return -1;
    }
    if (slot < 0 || !PyCallable_Check(fallback) || !PyCallable_Check(on_complete)
            || !PyCallable_Check(progressed)) {
        PyErr_SetString(PyExc_ValueError, "EffortGate: need slot >= 0 and callables");
        return -1;
    }
    Py_ssize_t index = -1;
    if (barrier != Py_None) {
        StepBarrierObject *b = (StepBarrierObject *)barrier;
        for (Py_ssize_t i = 0; i < b->n; i++) {
            if (b->slot[i] == slot) { index = i; }
        }
        if (index < 0) {
            PyErr_SetString(PyExc_ValueError, "EffortGate: the joint is not the barrier's");
            return -1;
        }
    }
    release(&self->latest); release(&self->stamp);
    if (sim_hold(latest, &self->latest, "d", -1, 1, "EffortGate: latest") < 0
            || sim_hold(stamp, &self->stamp, "q", sim_len(&self->latest), 1,
                        "EffortGate: latest_stamp") < 0) {
        release(&self->latest);
        return -1;
    }
    if (slot >= sim_len(&self->latest)) {
        release(&self->latest); release(&self->stamp);
        PyErr_SetString(PyExc_ValueError, "EffortGate: slot beyond the arrays");
        return -1;
    }
#define KEEP(field, value) Py_INCREF(value); Py_XSETREF(self->field, value)
    KEEP(layout, (CommandLayoutObject *)layout); KEEP(probe, (ProbeRingObject *)probe);
    KEEP(fallback, fallback); KEEP(on_complete, on_complete); KEEP(progressed, progressed);
    KEEP(latest_obj, latest); KEEP(stamp_obj, stamp);
    KEEP(counter, (StepCounterObject *)counter);
#undef KEEP
    Py_XSETREF(self->barrier, barrier == Py_None ? NULL
                                                 : (StepBarrierObject *)Py_NewRef(barrier));
    self->slot = slot;
    self->index = index;
    return 0;
}

static int EffortGate_traverse(EffortGate *self, visitproc visit, void *arg)
{
    Py_VISIT(self->layout); Py_VISIT(self->probe); Py_VISIT(self->barrier);
    Py_VISIT(self->fallback); Py_VISIT(self->on_complete); Py_VISIT(self->progressed);
    Py_VISIT(self->latest_obj); Py_VISIT(self->stamp_obj); Py_VISIT(self->counter);
    return 0;
}

static int EffortGate_clear(EffortGate *self)
{
    release(&self->latest); release(&self->stamp);
    Py_CLEAR(self->layout); Py_CLEAR(self->probe); Py_CLEAR(self->barrier);
    Py_CLEAR(self->fallback); Py_CLEAR(self->on_complete); Py_CLEAR(self->progressed);
    Py_CLEAR(self->latest_obj); Py_CLEAR(self->stamp_obj); Py_CLEAR(self->counter);
    return 0;
}

static void EffortGate_dealloc(EffortGate *self)
{
    PyObject_GC_UnTrack(self);
    EffortGate_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

#define GETTER(name) \
    static PyObject *EffortGate_get_##name(EffortGate *self, void *c) \
    { return PyLong_FromLongLong(self->name); }
GETTER(taken)
GETTER(fallbacks)
GETTER(stepped)
#undef GETTER

static PyGetSetDef EffortGate_getset[] = {
    {"stepped", (getter)EffortGate_get_stepped, NULL,
     "lockstep steps taken from an answer taken here", NULL},
    {"taken", (getter)EffortGate_get_taken, NULL, "answers taken here", NULL},
    {"fallbacks", (getter)EffortGate_get_fallbacks, NULL, "messages handed to Python", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject EffortGateType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_sim._effortgate.EffortGate",
    .tp_basicsize = sizeof(EffortGate),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_BASETYPE,
    .tp_doc = "EffortGate(layout, slot, fallback, latest, latest_stamp, probe, barrier, "
              "on_complete, progressed, counter): one joint's effort-command callback "
              "(effort_gate.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)EffortGate_init,
    .tp_dealloc = (destructor)EffortGate_dealloc,
    .tp_traverse = (traverseproc)EffortGate_traverse,
    .tp_clear = (inquiry)EffortGate_clear,
    .tp_call = (ternaryfunc)EffortGate_call,
    .tp_getset = EffortGate_getset,
};

static PyObject *bind(PyObject *module, PyObject *args)
{
    if (sim_bind_types(&types, args) < 0) { return NULL; }
    Py_RETURN_NONE;
}

static PyMethodDef module_methods[] = {
    {"bind", bind, METH_VARARGS,
     "bind(StepBarrier, ProbeRing, CommandLayout, StepCounter, BodyCache): the _simloop "
     "types the gate works on"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_effortgate",
    "The sim's nominal effort-command callback in C (effort_gate.py).", -1, module_methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__effortgate(void)
{
    if (PyType_Ready(&EffortGateType) < 0) { return NULL; }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) { return NULL; }
    if (PyModule_AddObjectRef(m, "EffortGate", (PyObject *)&EffortGateType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
