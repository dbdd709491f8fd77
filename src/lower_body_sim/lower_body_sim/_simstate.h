/*
 * The typed state of the sim's loop, shared by the compiled types of _simloop: each is one
 * object with a Python API (its pure-Python twin is the reference) whose C functions the
 * effort gate and the nominal step call directly. No field here is any other object's
 * attribute: arrays are buffers held for the object's life, callables are handed in.
 */
#ifndef LOWER_BODY_SIM_SIMSTATE_H
#define LOWER_BODY_SIM_SIMSTATE_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <string.h>

#include "_step_math.h"

#define SIM_MAX_JOINTS 64
#define PROBE_RING 64 /* probe.py's _RING */

/* --- held buffers ---------------------------------------------------------------------- */

/* Hold obj's buffer as a 1-d C-contiguous array of format fmt ("d", "?", or "q": int64)
 * with at least n items (n < 0: any), writable if asked; TypeError if it is not one. */
int sim_hold(PyObject *obj, Buf *b, const char *fmt, Py_ssize_t n, int writable,
             const char *what);

static inline double *sim_d(Buf *b) { return (double *)b->view.buf; }
static inline long long *sim_q(Buf *b) { return (long long *)b->view.buf; }
static inline char *sim_c(Buf *b) { return (char *)b->view.buf; }
static inline Py_ssize_t sim_len(Buf *b) { return b->view.shape[0]; }

long long sim_monotonic_ns(void); /* time.monotonic_ns / perf_counter_ns's clock */

/* --- StepBarrier (lockstep.py) ---------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    PyObject *joints;       /* tuple of str: the joints a step waits for */
    PyObject *efforts_obj;  /* float64 array, one item per joint of the table */
    PyObject *copy;         /* efforts_obj.copy */
    Buf efforts;
    Py_ssize_t n;           /* len(joints) */
    Py_ssize_t slot[SIM_MAX_JOINTS]; /* joints[i]'s index in the joint table */
    unsigned long long expected, have; /* bit i: joints[i] */
    long long stamp_ns, ignored;
} StepBarrierObject;

extern PyTypeObject StepBarrierType;
Py_ssize_t barrier_index(StepBarrierObject *b, PyObject *joint); /* -1: not a joint */

static inline void barrier_open(StepBarrierObject *b, long long stamp_ns)
{
    b->stamp_ns = stamp_ns;
    b->have = 0;
    double *e = sim_d(&b->efforts);
    for (Py_ssize_t i = 0; i < sim_len(&b->efforts); i++) { e[i] = 0.0; }
}

static inline int barrier_complete(StepBarrierObject *b)
{
    return (b->expected & ~b->have) == 0;
}

/* --- ProbeRing (probe.py) ---------------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    long long n_driven, dt_ns;
    long long step_of[PROBE_RING], pub_ns[PROBE_RING], answers[PROBE_RING];
    long long samples, first_step, first_wall_ns, last_step, last_wall_ns;
    PyObject *at_obj, *lat_obj; /* int64 arrays: the latency samples' ring */
    Buf at, lat;
} ProbeRingObject;

extern PyTypeObject ProbeRingType;

static inline long long floor_div(long long a, long long b)
{
    long long q = a / b;
    return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

static inline Py_ssize_t ring_slot(long long step)
{
    long long s = step % PROBE_RING;
    return (Py_ssize_t)(s < 0 ? s + PROBE_RING : s);
}

static inline void probe_published(ProbeRingObject *p, long long step, long long now_ns)
{
    if (step < 0) { return; } /* no step before 0: -1 marks a slot never published */
    Py_ssize_t slot = ring_slot(step);
    if (p->step_of[slot] == step) { return; } /* a re-send keeps the first time */
    p->step_of[slot] = step;
    p->pub_ns[slot] = now_ns;
    p->answers[slot] = 0;
    if (p->first_step < 0) {
        p->first_step = step;
        p->first_wall_ns = now_ns;
    }
    p->last_step = step;
    p->last_wall_ns = now_ns;
}

static inline void probe_answered(ProbeRingObject *p, long long stamp_ns, long long now_ns)
{
    long long step = floor_div(stamp_ns, p->dt_ns);
    if (step < 0) { return; } /* stamped before step 0: no step of the ring */
    Py_ssize_t slot = ring_slot(step);
    if (p->step_of[slot] != step) { return; }
    if (++p->answers[slot] == p->n_driven) {
        Py_ssize_t n = sim_len(&p->lat);
        Py_ssize_t k = (Py_ssize_t)(p->samples % n);
        sim_q(&p->at)[k] = p->pub_ns[slot];
        sim_q(&p->lat)[k] = now_ns - p->pub_ns[slot];
        p->samples++;
    }
}


/* --- CommandLayout (command_layout.py) ---------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    PyObject *segments;     /* the learnt ((start, end, bytes), ...), or () */
    Py_ssize_t length;      /* -1: no layout known */
    Py_ssize_t effort_at;
} CommandLayoutObject;

extern PyTypeObject CommandLayoutType;

/* The effort's offset in buf if buf has the learnt layout (its length, its skeleton's
 * bytes), else -1. */
static inline Py_ssize_t layout_effort_at(CommandLayoutObject *l, const unsigned char *buf, Py_ssize_t len)
{
    if (l->length < 0 || len != l->length) { return -1; }
    Py_ssize_t n = PyTuple_GET_SIZE(l->segments);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *seg = PyTuple_GET_ITEM(l->segments, i); /* checked by learn() */
        Py_ssize_t start = PyLong_AsSsize_t(PyTuple_GET_ITEM(seg, 0));
        PyObject *b = PyTuple_GET_ITEM(seg, 2);
        if (memcmp(buf + start, PyBytes_AS_STRING(b), (size_t)PyBytes_GET_SIZE(b)) != 0) {
            return -1;
        }
    }
    return l->effort_at;
}


/* --- StepCounter (step_counter.py) -------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    long long step, dt_ns;
} StepCounterObject;

extern PyTypeObject StepCounterType;

/* --- BodyCache (body_cache.py) ------------------------------------------------------------ */

typedef struct {
    PyObject_HEAD
    PyObject *q_obj, *v_obj, *d_obj, *k_obj, *c_obj;
    Buf q, v, d, k, c;      /* reading (n), driven indices (m), K (m x m), c (m) */
    int fresh, ready, retired;
} BodyCacheObject;

extern PyTypeObject BodyCacheType;

/* --- the hot paths (_effortgate, _nominalstep) ---------------------------------------------- */

/* The state types a hot path works on, handed to its module's bind() by the Python module
 * that builds it (they live in _simloop): each must be the type of that struct. */
typedef struct {
    PyTypeObject *barrier, *probe, *layout, *counter, *cache;
} SimTypes;

int sim_bind_types(SimTypes *types, PyObject *args);
int sim_bound(const SimTypes *types, const char *who);

#endif
