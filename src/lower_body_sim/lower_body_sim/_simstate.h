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
void barrier_open(StepBarrierObject *b, long long stamp_ns);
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
void probe_published(ProbeRingObject *p, long long step, long long now_ns);
void probe_answered(ProbeRingObject *p, long long stamp_ns, long long now_ns);

/* --- CommandLayout (command_layout.py) ---------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    PyObject *segments;     /* the learnt ((start, end, bytes), ...), or () */
    Py_ssize_t length;      /* -1: no layout known */
    Py_ssize_t effort_at;
} CommandLayoutObject;

extern PyTypeObject CommandLayoutType;
Py_ssize_t layout_effort_at(CommandLayoutObject *l, const unsigned char *buf, Py_ssize_t len);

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

/* --- the hot paths ------------------------------------------------------------------------ */

extern PyTypeObject EffortGateType;
extern PyTypeObject NominalStepType;

#endif
