/*
 * The sim's nominal step in C: SimNode._advance, PybulletLowerBody.step and
 * SimNode._publish_state for the case that runs at every step: nothing braked, the rotor
 * shaping prepared, no sensor noise, the run not at its last step. See nominal_step.py for
 * what it is and how it is tested.
 *
 * The reference is the Python path. The step works on the typed state the Python path
 * uses too (the StepCounter, the StepBarrier, the ProbeRing, the physics' BodyCache; the
 * node's, physics' and sensor's arrays as held buffers) and calls only what it was handed:
 * pybullet's functions, the publish, the tail (task-rate copy and /clock), the re-send
 * schedule's progressed and the physics' prepare. It first decides, changing nothing,
 * whether the step is that case (else it returns False and Python steps); then it makes
 * the Python path's changes in its order: the brakes forget where they engaged, the
 * commands are limited (PybulletLowerBody._limit) and shaped (K tau + c), pybullet gets
 * them and steps, the cache is forgotten, the step is counted, the re-send pushed back,
 * the barrier opened, pybullet read (into the cache, as read() does), the encoders
 * quantised (Sensor.read), /joint_states laid out (JointStateWriter's template) and
 * published, the tail or just the probe's publish time, and last prepare().
 */
#include "_simstate.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

typedef struct {
    PyObject_HEAD
    StepCounterObject *counter;
    StepBarrierObject *barrier;
    ProbeRingObject *probe;
    BodyCacheObject *cache;
    PyObject *arrays;        /* the held arrays' owners, kept alive */
    Buf braked, brake_at, applied, true_q, true_v, driven, neg_peak, peak, quantised, qsteps;
    PyObject *set_motors, *motor_args, *step_simulation, *get_joint_states, *state_args,
        *client, *publish, *publish_tail, *prepare, *progressed, *template;
    PyObject *kw_motors, *kw_client; /* ("forces", "physicsClientId"), ("physicsClientId",) */
    Py_ssize_t n, stamp_at, at_q, at_v, at_e;
    long long max_steps, task_period, clock_period;
    int shaping, quiet;
    long long steps, declined;
} NominalStep;

static SimTypes types; /* bind() */

static void put_u32_le(unsigned char *p, uint32_t x)
{
    p[0] = (unsigned char)x; p[1] = (unsigned char)(x >> 8);
    p[2] = (unsigned char)(x >> 16); p[3] = (unsigned char)(x >> 24);
}

static void put_f64_le(unsigned char *p, double x)
{
    memcpy(p, &x, 8); /* x86-64 and every ROS 2 tier-1 target are little-endian */
}

/* 1 if the step is the nominal case, 0 if not. Changes nothing. */
static int decide(NominalStep *self, Buf *e)
{
    Py_ssize_t n = self->n;
    if (!self->shaping || !self->quiet) { return 0; }
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!isfinite(sim_d(e)[i])) { return 0; } /* Python raises */
        if (sim_c(&self->braked)[i]) { return 0; }
    }
    long long step = self->counter->step;
    if (self->max_steps && step + 1 >= self->max_steps) { return 0; } /* the last: Python's */
    long long stamp = (step + 1) * self->counter->dt_ns;
    if (stamp < 0 || stamp / 1000000000LL > INT32_MAX) { return 0; }
    BodyCacheObject *c = self->cache;
    return c->ready && !c->retired && sim_len(&c->d) > 0;
}

static PyObject *call_kw(PyObject *fn, PyObject *const *args, size_t nargs, PyObject *kwnames)
{
    return PyObject_Vectorcall(fn, args, nargs, kwnames);
}

static int take_step(NominalStep *self, Buf *e)
{
    Py_ssize_t n = self->n;
    BodyCacheObject *cache = self->cache;
    Py_ssize_t m = sim_len(&cache->d);
    const long long *d = sim_q(&cache->d);
    double *applied = sim_d(&self->applied);
    PyObject *forces = NULL, *res = NULL, *states = NULL, *seq = NULL, *msg = NULL;
    int r = -1;

    /* SimNode._advance: nothing braked, every brake forgets where it engaged */
    for (Py_ssize_t i = 0; i < sim_len(&self->brake_at); i++) { sim_d(&self->brake_at)[i] = NAN; }

    /* PybulletLowerBody.step: _limit, then K tau[d] + c, then pybullet */
    for (Py_ssize_t i = 0; i < n; i++) {
        double l = limit_one(sim_d(e)[i], sim_d(&self->neg_peak)[i], sim_d(&self->peak)[i]);
        applied[i] = sim_c(&self->driven)[i] ? l : 0.0;
    }
    if ((forces = PyList_New(m)) == NULL) { goto done; }
    const double *k = sim_d(&cache->k), *c = sim_d(&cache->c);
    for (Py_ssize_t i = 0; i < m; i++) {
        double t = 0.0;
        for (Py_ssize_t j = 0; j < m; j++) { t += k[i * m + j] * applied[d[j]]; }
        PyObject *f = PyFloat_FromDouble(t + c[i]);
        if (f == NULL) { goto done; }
        PyList_SET_ITEM(forces, i, f);
    }
    {
        PyObject *args[] = {PyTuple_GET_ITEM(self->motor_args, 0),
                            PyTuple_GET_ITEM(self->motor_args, 1),
                            PyTuple_GET_ITEM(self->motor_args, 2), forces, self->client};
        if ((res = call_kw(self->set_motors, args, 3, self->kw_motors)) == NULL) { goto done; }
        Py_CLEAR(res);
        PyObject *sargs[] = {self->client};
        if ((res = call_kw(self->step_simulation, sargs, 0, self->kw_client)) == NULL) {
            goto done;
        }
        Py_CLEAR(res);
    }
    cache->fresh = cache->ready = 0;

    /* the node: the step, the re-send pushed back, the barrier opened */
    long long step = ++self->counter->step, stamp = step * self->counter->dt_ns;
    {
        long long now = sim_monotonic_ns();
        PyObject *t = PyFloat_FromDouble((double)(now / 1000000000LL)
                                         + (double)(now % 1000000000LL) * 1e-9);
        if (t == NULL) { goto done; }
        res = PyObject_CallOneArg(self->progressed, t);
        Py_DECREF(t);
        if (res == NULL) { goto done; }
        Py_CLEAR(res);
    }
    barrier_open(self->barrier, stamp);

    /* SimNode._publish_state: read (into the cache, as read() does; the node's copies) */
    {
        PyObject *args[] = {PyTuple_GET_ITEM(self->state_args, 0),
                            PyTuple_GET_ITEM(self->state_args, 1), self->client};
        if ((states = call_kw(self->get_joint_states, args, 2, self->kw_client)) == NULL) {
            goto done;
        }
    }
    if ((seq = PySequence_Fast(states, "getJointStates: not a sequence")) == NULL) { goto done; }
    if (PySequence_Fast_GET_SIZE(seq) != n) {
        PyErr_SetString(PyExc_ValueError, "NominalStep: one joint state per joint expected");
        goto done;
    }
    double *q = sim_d(&cache->q), *v = sim_d(&cache->v);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *s = PySequence_Fast_GET_ITEM(seq, i);
        if (!PyTuple_Check(s) || PyTuple_GET_SIZE(s) < 2) {
            PyErr_SetString(PyExc_TypeError, "NominalStep: a joint state is not a tuple");
            goto done;
        }
        double qi = PyFloat_AsDouble(PyTuple_GET_ITEM(s, 0));
        double vi = PyFloat_AsDouble(PyTuple_GET_ITEM(s, 1));
        if ((qi == -1.0 || vi == -1.0) && PyErr_Occurred()) { goto done; }
        q[i] = sim_d(&self->true_q)[i] = qi;
        v[i] = sim_d(&self->true_v)[i] = vi;
    }
    cache->fresh = 1;

    /* Sensor.read (no noise): the quantised joints to their nearest encoder step; then the
     * message (JointStateWriter.serialize: the template, the stamp, q_m, v, applied) */
    Py_ssize_t len = PyBytes_GET_SIZE(self->template);
    if ((msg = PyBytes_FromStringAndSize(NULL, len)) == NULL) { goto done; }
    unsigned char *buf = (unsigned char *)PyBytes_AS_STRING(msg);
    memcpy(buf, PyBytes_AS_STRING(self->template), (size_t)len);
    put_u32_le(buf + self->stamp_at, (uint32_t)(int32_t)(stamp / 1000000000LL));
    put_u32_le(buf + self->stamp_at + 4, (uint32_t)(stamp % 1000000000LL));
    double q_m[SIM_MAX_JOINTS];
    for (Py_ssize_t i = 0; i < n; i++) { q_m[i] = q[i]; }
    for (Py_ssize_t j = 0; j < sim_len(&self->quantised); j++) {
        long long i = sim_q(&self->quantised)[j];
        double s = sim_d(&self->qsteps)[j];
        q_m[i] = nearbyint(q_m[i] / s) * s; /* np.rint: to nearest, ties to even */
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        put_f64_le(buf + self->at_q + 8 * i, q_m[i]);
        put_f64_le(buf + self->at_v + 8 * i, v[i]);
        put_f64_le(buf + self->at_e + 8 * i, applied[i]);
    }
    if ((res = PyObject_CallOneArg(self->publish, msg)) == NULL) { goto done; }
    Py_CLEAR(res);

    /* the tail: the task-rate copy and /clock in Python when due, else the probe here */
    int task_due = self->task_period > 0 && step % self->task_period == 0;
    int clock_due = self->clock_period <= 0 || step % self->clock_period == 0;
    if (task_due || clock_due) {
        if ((res = PyObject_CallOneArg(self->publish_tail, msg)) == NULL) { goto done; }
        Py_CLEAR(res);
    } else {
        probe_published(self->probe, step, sim_monotonic_ns());
    }

    /* the next step's shaping terms, while the slaves compute */
    if ((res = PyObject_CallNoArgs(self->prepare)) == NULL) { goto done; }
    Py_CLEAR(res);
    r = 0;
done:
    Py_XDECREF(forces); Py_XDECREF(res); Py_XDECREF(states); Py_XDECREF(seq);
    Py_XDECREF(msg);
    return r;
}

static PyObject *NominalStep_call(NominalStep *self, PyObject *args, PyObject *kwargs)
{
    PyObject *efforts;
    if (!PyArg_ParseTuple(args, "O", &efforts)) { return NULL; }
    if (kwargs != NULL && PyDict_GET_SIZE(kwargs)) {
        PyErr_SetString(PyExc_TypeError, "NominalStep takes the efforts only");
        return NULL;
    }
    Buf e = {0};
    if (sim_hold(efforts, &e, "d", self->n, 0, "NominalStep: efforts") < 0) {
        PyErr_Clear(); /* another shape or type: Python's, which checks it */
        self->declined++;
        Py_RETURN_FALSE;
    }
    PyObject *result = NULL;
    if (!decide(self, &e)) {
        self->declined++;
        result = Py_NewRef(Py_False);
    } else if (take_step(self, &e) == 0) {
        self->steps++;
        result = Py_NewRef(Py_True);
    }
    release(&e);
    return result;
}

/* Hold arrays[i] into *b as sim_hold does; keeps nothing on failure. */
static int hold_item(PyObject *arrays, Py_ssize_t i, Buf *b, const char *fmt, Py_ssize_t n,
                     int writable, const char *what)
{
    release(b);
    return sim_hold(PyTuple_GET_ITEM(arrays, i), b, fmt, n, writable, what);
}

static void release_all(NominalStep *self)
{
    release(&self->braked); release(&self->brake_at); release(&self->applied);
    release(&self->true_q); release(&self->true_v); release(&self->driven);
    release(&self->neg_peak); release(&self->peak); release(&self->quantised);
    release(&self->qsteps);
}

static int NominalStep_init(NominalStep *self, PyObject *args, PyObject *kwargs)
{
    static char *kwlist[] = {"counter", "barrier", "probe", "cache", "arrays", "scalars",
                             "layout", "calls", NULL};
    PyObject *counter, *barrier, *probe, *cache, *arrays, *scalars, *layout, *calls;
    if (!sim_bound(&types, "NominalStep")) { return -1; }
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "O!O!O!O!O!O!O!O!", kwlist,
                                     types.counter, &counter, types.barrier, &barrier,
                                     types.probe, &probe, types.cache, &cache,
                                     &PyTuple_Type, &arrays, &PyTuple_Type, &scalars,
                                     &PyTuple_Type, &layout, &PyTuple_Type, &calls)) {
        return -1;
    }
    /* arrays: (braked, brake_at, applied, true_q, true_v, driven, neg_peak, peak,
     * quantised, quantisation steps) */
    if (PyTuple_GET_SIZE(arrays) != 10) {
        PyErr_SetString(PyExc_TypeError, "NominalStep: ten arrays");
        return -1;
    }
    Py_ssize_t n = PyObject_Length(PyTuple_GET_ITEM(arrays, 2));
    if (n < 0) { return -1; }
    if (n > SIM_MAX_JOINTS || n != sim_len(&((BodyCacheObject *)cache)->q)) {
        PyErr_SetString(PyExc_ValueError, "NominalStep: at most 64 joints, the cache's");
        return -1;
    }
    if (hold_item(arrays, 0, &self->braked, "?", n, 0, "NominalStep: braked") < 0
            || hold_item(arrays, 1, &self->brake_at, "d", n, 1, "NominalStep: brake_at") < 0
            || hold_item(arrays, 2, &self->applied, "d", n, 1, "NominalStep: applied") < 0
            || hold_item(arrays, 3, &self->true_q, "d", n, 1, "NominalStep: true_q") < 0
            || hold_item(arrays, 4, &self->true_v, "d", n, 1, "NominalStep: true_v") < 0
            || hold_item(arrays, 5, &self->driven, "?", n, 0, "NominalStep: driven") < 0
            || hold_item(arrays, 6, &self->neg_peak, "d", n, 0, "NominalStep: neg_peak") < 0
            || hold_item(arrays, 7, &self->peak, "d", n, 0, "NominalStep: peak") < 0
            || hold_item(arrays, 8, &self->quantised, "q", -1, 0, "NominalStep: quantised") < 0
            || hold_item(arrays, 9, &self->qsteps, "d", sim_len(&self->quantised), 0,
                         "NominalStep: quantisation steps") < 0) {
        release_all(self);
        return -1;
    }
    for (Py_ssize_t j = 0; j < sim_len(&self->quantised); j++) {
        long long i = sim_q(&self->quantised)[j];
        if (i < 0 || i >= n) {
            release_all(self);
            PyErr_SetString(PyExc_ValueError, "NominalStep: a quantised joint out of range");
            return -1;
        }
    }
    /* scalars: (max_steps, task_period (0: none), clock_period, shaping, quiet) */
    long long max_steps, task_period, clock_period;
    int shaping, quiet;
    /* layout: (template, stamp_at, at_q, at_v, at_e) */
    PyObject *template;
    Py_ssize_t stamp_at, at_q, at_v, at_e;
    /* calls: (set_motors, motor_args, step_simulation, get_joint_states, state_args, client,
     * publish, publish_tail, prepare, progressed) */
    PyObject *set_motors, *motor_args, *step_sim, *get_states, *state_args, *client,
        *publish, *tail, *prepare, *progressed;
    if (!PyArg_ParseTuple(scalars, "LLLpp", &max_steps, &task_period, &clock_period, &shaping,
                          &quiet)
            || !PyArg_ParseTuple(layout, "O!nnnn", &PyBytes_Type, &template, &stamp_at, &at_q,
                                 &at_v, &at_e)
            || !PyArg_ParseTuple(calls, "OO!OOO!OOOOO", &set_motors, &PyTuple_Type,
                                 &motor_args, &step_sim, &get_states, &PyTuple_Type,
                                 &state_args, &client, &publish, &tail, &prepare,
                                 &progressed)) {
        release_all(self);
        return -1;
    }
    Py_ssize_t len = PyBytes_GET_SIZE(template);
    int ok = stamp_at >= 0 && stamp_at + 8 <= len && PyTuple_GET_SIZE(motor_args) == 3
             && PyTuple_GET_SIZE(state_args) == 2;
    Py_ssize_t at[3] = {at_q, at_v, at_e};
    for (int i = 0; i < 3; i++) { ok = ok && at[i] >= 0 && at[i] + 8 * n <= len; }
    PyObject *fns[] = {set_motors, step_sim, get_states, publish, tail, prepare, progressed};
    for (int i = 0; i < 7; i++) { ok = ok && PyCallable_Check(fns[i]); }
    if (!ok) {
        release_all(self);
        PyErr_SetString(PyExc_ValueError, "NominalStep: a layout beyond its template, or "
                        "something to call that is not callable");
        return -1;
    }
    PyObject *kw_motors = Py_BuildValue("(ss)", "forces", "physicsClientId");
    PyObject *kw_client = kw_motors ? Py_BuildValue("(s)", "physicsClientId") : NULL;
    if (kw_client == NULL) { Py_XDECREF(kw_motors); release_all(self); return -1; }
#define KEEP(field, value) Py_INCREF(value); Py_XSETREF(self->field, value)
    KEEP(counter, (StepCounterObject *)counter); KEEP(barrier, (StepBarrierObject *)barrier);
    KEEP(probe, (ProbeRingObject *)probe); KEEP(cache, (BodyCacheObject *)cache);
    KEEP(arrays, arrays); KEEP(template, template);
    KEEP(set_motors, set_motors); KEEP(motor_args, motor_args); KEEP(step_simulation, step_sim);
    KEEP(get_joint_states, get_states); KEEP(state_args, state_args); KEEP(client, client);
    KEEP(publish, publish); KEEP(publish_tail, tail); KEEP(prepare, prepare);
    KEEP(progressed, progressed);
#undef KEEP
    Py_XSETREF(self->kw_motors, kw_motors);
    Py_XSETREF(self->kw_client, kw_client);
    self->n = n;
    self->stamp_at = stamp_at;
    self->at_q = at_q; self->at_v = at_v; self->at_e = at_e;
    self->max_steps = max_steps;
    self->task_period = task_period;
    self->clock_period = clock_period;
    self->shaping = shaping;
    self->quiet = quiet;
    return 0;
}

#define EACH_OBJECT(X) \
    X(counter) X(barrier) X(probe) X(cache) X(arrays) X(template) X(set_motors) \
    X(motor_args) X(step_simulation) X(get_joint_states) X(state_args) X(client) X(publish) \
    X(publish_tail) X(prepare) X(progressed) X(kw_motors) X(kw_client)

static int NominalStep_traverse(NominalStep *self, visitproc visit, void *arg)
{
#define V(f) Py_VISIT(self->f);
    EACH_OBJECT(V)
#undef V
    return 0;
}

static int NominalStep_clear(NominalStep *self)
{
    release_all(self);
#define C(f) Py_CLEAR(self->f);
    EACH_OBJECT(C)
#undef C
    return 0;
}

static void NominalStep_dealloc(NominalStep *self)
{
    PyObject_GC_UnTrack(self);
    NominalStep_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *NominalStep_get_steps(NominalStep *self, void *c)
{
    return PyLong_FromLongLong(self->steps);
}

static PyObject *NominalStep_get_declined(NominalStep *self, void *c)
{
    return PyLong_FromLongLong(self->declined);
}

static PyGetSetDef NominalStep_getset[] = {
    {"steps", (getter)NominalStep_get_steps, NULL, "steps taken here", NULL},
    {"declined", (getter)NominalStep_get_declined, NULL, "steps handed to Python", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject NominalStepType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_sim._nominalstep.NominalStep",
    .tp_basicsize = sizeof(NominalStep),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_BASETYPE,
    .tp_doc = "NominalStep(counter, barrier, probe, cache, arrays, scalars, layout, calls): "
              "step(efforts) -> bool, the sim's nominal step (nominal_step.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)NominalStep_init,
    .tp_dealloc = (destructor)NominalStep_dealloc,
    .tp_traverse = (traverseproc)NominalStep_traverse,
    .tp_clear = (inquiry)NominalStep_clear,
    .tp_call = (ternaryfunc)NominalStep_call,
    .tp_getset = NominalStep_getset,
};

static PyObject *bind(PyObject *module, PyObject *args)
{
    if (sim_bind_types(&types, args) < 0) { return NULL; }
    Py_RETURN_NONE;
}

static PyMethodDef module_methods[] = {
    {"bind", bind, METH_VARARGS,
     "bind(StepBarrier, ProbeRing, CommandLayout, StepCounter, BodyCache): the _simloop "
     "types the step works on"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_nominalstep", "The sim's nominal step in C (nominal_step.py).",
    -1, module_methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__nominalstep(void)
{
    if (PyType_Ready(&NominalStepType) < 0) { return NULL; }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) { return NULL; }
    if (PyModule_AddObjectRef(m, "NominalStep", (PyObject *)&NominalStepType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
