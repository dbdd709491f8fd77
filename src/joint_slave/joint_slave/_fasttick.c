/*
 * A slave's nominal servo tick in C: the /joint_states callback for the one case that runs
 * at 1 kHz. See fast_tick.py for what it is, when it applies and how it is tested.
 *
 * The reference is Python: SlaveLoop.on_joint_states_raw -> try_tick ->
 * JointServo.update (TRACK) -> ppd_torque (Eq. 26, 30) -> motor_output (Eq. 21-24). This
 * file repeats exactly that arithmetic, operation by operation and in the same order (IEEE
 * doubles, no contraction into FMA: -ffp-contract=off), so that its effort is bit-identical
 * to the Python tick's; the tests compare the two on random and boundary inputs. Everything
 * that is not the nominal case (another message layout, a re-sent or older step, no
 * set-point or one that is due in lockstep, a stale one, an absurd or over-speed reading,
 * a non-finite value anywhere, a latched or de-energised servo, a lost sensor or master,
 * a listener on the state topic) goes to the Python callback untouched, before anything is
 * changed. The loop's state is one typed object the loop and its servo use too
 * (_loopstate.h, the twin of loop_state.LoopState): this reads its fields and, after a
 * tick, writes what the Python tick writes, except the reading and the output, which the
 * loop builds from here when it needs them (SlaveLoop._take_compiled_tick). Everything
 * else it needs is handed to it: the servo's constants, the message layouts, the
 * functions that give the publishers' handles.
 */
#include "_loopstate.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

#include <rcl/error_handling.h>
#include <rcl/guard_condition.h>
#include <rcl/publisher.h>
#include <rcl/subscription.h>
#include <rcutils/allocator.h>
#include <rmw/serialized_message.h>

#include "_writerset.h" /* lower_body_runtime's: the WriterSet check of each sample */

static const WriterSetApi *writers_api = NULL; /* bind_writers() */

/* The servo's constants, as fast_tick.constants() returns them (order matters). */
enum {
    K_ETA, K_I_EFF, K_B_EFF, K_Q_MIN, K_Q_MAX, K_V_MAX, K_A_MAX, K_PEAK, K_USE_FF, K_KP, K_KD,
    K_HOLD_TIMEOUT, K_BRAKE_TIMEOUT, K_KT, K_RA, K_I_MAX, K_V_LIM, K_KB, K_GEAR, K_SANE_Q,
    K_SANE_V, K_MAX_JUMP_NS, K_MAX_LEAD_NS, K_MAX_VALID_NS, K_COUNT
};

typedef struct {
    double q_d, v_d, a_d, ff, tau_a, effort, current, voltage, error;
    int saturated;
} Tick;

/* What a tick needs to know of the loop, read by read_snap() from the LoopState (with the
 * GIL): the GIL-held callback reads it at each message, resume() once for the receive
 * thread. MAX_* bound what is kept; a layout beyond them is not nominal (Python ticks). */
#define MAX_SEGMENTS 32
#define MAX_SKELETON 4096

/* A message layout as cdr.py's _skeleton() describes it: its length and every byte but
 * the stamps, values and padding. Two messages of one length and skeleton have one layout. */
typedef struct {
    Py_ssize_t length;   /* -1: none known */
    int n_segments;
    Py_ssize_t seg_start[MAX_SEGMENTS], seg_len[MAX_SEGMENTS];
    unsigned char skeleton[MAX_SKELETON];
} Layout;

/* The /joint_states reader's known layout, and its joint's offsets (set_layout). */
typedef struct {
    Layout layout;
    Py_ssize_t at[3];    /* position, velocity, effort; -1: none */
} EntryLayout;

typedef struct {
    int nominal;         /* no flag of the loop sends this message to Python */
    const EntryLayout *js; /* the FastTick's (changed only by set_layout, paused) */
    long long last_stamp;
    int lockstep, state_readers, sensor_lost;
    int n_sp, keep;
    Sp sp[MAX_SETPOINTS]; /* SetpointBuffer.items, oldest first; keep: SetpointBuffer.keep */
    double k[K_COUNT];
    const rcl_publisher_t *effort_pub, *state_pub; /* resume() only */
} Snap;

/* Set-points kept for Python, oldest first (keep last SP_QUEUE: Python takes them within
 * a wake, and a set-point SP_QUEUE behind is long stale). Buffers malloc'ed: the receive
 * thread fills them without the GIL. */
#define SP_QUEUE 16

typedef struct {
    unsigned char *buf[SP_QUEUE];
    size_t len[SP_QUEUE], cap[SP_QUEUE];
    int head, count;
} Queue;

typedef struct {
    PyObject_HEAD
    LoopStateObject *loop;  /* the loop's state, shared with the node and its servo */
    PyObject *fallback;     /* the node's Python callback, bytes -> None */
    PyObject *make_reading; /* JointReading */
    PyObject *make_output;  /* (t, q, v, effort, error, current, voltage, saturated) ->
                               ServoOutput of a TRACK tick */
    PyObject *error_type;   /* rclpy's RCLError */
    PyObject *effort_pointer, *state_pointer; /* () -> the rcl publisher's address */
    double k[K_COUNT];      /* the servo's constants */
    EntryLayout js;         /* the /joint_states layout (set_layout); length -1: none */
    unsigned char *effort_template; /* the effort message, stamp and value to patch */
    Py_ssize_t effort_len, effort_stamp_at, effort_value_at;
    unsigned char *state_template;  /* the servo-state message (set_state_template), its */
    Py_ssize_t state_len, state_data_at; /* nine values at state_data_at; NULL: Python's */
    unsigned char *state_buf;       /* state_len bytes: the template, values patched in */
    long long states;    /* servo states published here */
    long long ticks;     /* ticks taken here, for the tests and the bench */
    int has_last;        /* the values of the last tick taken here */
    long long last_t;
    double last_q, last_v, last_e;
    Tick last;
    long long fallbacks; /* messages handed to Python */
    /* --- the tick in Fast DDS's receive thread (attach(); fast_tick.py, ReceiveThreadTick) ---
     * lock guards everything below and, once attached, last*, has_last, cmd and state_buf:
     * the receive thread and the Python thread both tick here. The receive thread never
     * takes the GIL; the Python thread holds lock only around C code (no Python runs). */
    pthread_mutex_t lock;
    int attached, armed;
    const rcl_subscription_t *rx_sub;         /* /joint_states, taken in the receive thread */
    const rcl_guard_condition_t *rx_guard;    /* wakes Python for a handed-over message */
    rcl_serialized_message_t rx_msg;
    Snap *armed_snap;                         /* the node's state as resume() read it */
    Snap *next_snap, *call_snap;              /* resume()'s next one; FastTick_call's */
    int has_cmd;
    unsigned char *cmd;                       /* the last effort command (effort_len bytes) */
    unsigned char *handoff;                   /* a message for Python (keep last, as depth 1) */
    size_t handoff_len, handoff_cap;
    int has_handoff;
    long long pending_ticks, pending_sat;     /* taken in the receive thread, not yet synced */
    int pending_wall;
    double wall;                              /* time.monotonic() of the newest reading */
    long long rx_ticks, rx_resends, rx_older, handoffs, rx_errors;
    /* --- set-points filed in the receive thread (attach() with their reader) --- */
    const rcl_subscription_t *sp_sub;
    rcl_serialized_message_t sp_msg;
    Layout sp_layout;                         /* the master's set-point layout, */
    Py_ssize_t sp_stamp_at, sp_values_at[4], sp_duration_at; /* and its offsets */
    int sp_filed;                             /* armed_snap->sp changed since resume() */
    Queue sp_queue;                           /* for Python (take_setpoints) */
    long long rx_filed, rx_duplicates, sp_handoffs, sp_dropped;
    /* the WriterSets (or NULL) the samples of each reader must pass (attach()) */
    PyObject *rx_writers, *sp_writers;
} FastTick;

/* ServoMode.TRACK (servo.py): the only mode a tick taken here is in. */
#define MODE_TRACK 1

/* Python's max(x, y) and min(x, y) for two floats: the first unless the second is
 * strictly greater (smaller). Not fmax/fmin, which may differ on signed zeros. */
static inline double py_max(double x, double y) { return y > x ? y : x; }
static inline double py_min(double x, double y) { return y < x ? y : x; }

static double read_f64(const unsigned char *p, int little)
{
    unsigned char b[8];
    if (little) {
        memcpy(b, p, 8);
    } else {
        for (int i = 0; i < 8; ++i) { b[i] = p[7 - i]; }
    }
    double d;
    memcpy(&d, b, 8); /* x86-64 and every ROS 2 tier-1 target are little-endian */
    return d;
}

static uint32_t read_u32(const unsigned char *p, int little)
{
    return little ? (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16
                        | (uint32_t)p[3] << 24
                  : (uint32_t)p[3] | (uint32_t)p[2] << 8 | (uint32_t)p[1] << 16
                        | (uint32_t)p[0] << 24;
}


/* JointServo.update for TRACK, from the desired motion on: 0 if any step is not nominal. */
static int track(const double *k, double q, double v, double q_d, double v_d, double a_d,
                 double ff, Tick *out)
{
    if (!(isfinite(q_d) && isfinite(v_d) && isfinite(a_d) && isfinite(ff))) { return 0; }
    /* _limit_desired */
    if (q_d <= k[K_Q_MIN]) {
        q_d = k[K_Q_MIN]; v_d = py_max(v_d, 0.0); a_d = py_max(a_d, 0.0);
    } else if (q_d >= k[K_Q_MAX]) {
        q_d = k[K_Q_MAX]; v_d = py_min(v_d, 0.0); a_d = py_min(a_d, 0.0);
    }
    v_d = py_min(py_max(v_d, -k[K_V_MAX]), k[K_V_MAX]);
    a_d = py_min(py_max(a_d, -k[K_A_MAX]), k[K_A_MAX]);
    double peak = k[K_PEAK];
    ff = py_min(py_max(ff, -peak), peak);
    double eta = k[K_ETA];
    /* ppd_torque(gains, i_eff, b_eff, η q_d, η v_d, η a_d, η q, η v, ff / η) */
    double theta_d = eta * q_d, dtheta_d = eta * v_d, ddtheta_d = eta * a_d;
    double theta_a = eta * q, dtheta_a = eta * v, ff_a = ff / eta;
    double tau_hat = ddtheta_d + k[K_KD] * (dtheta_d - dtheta_a)
                     + k[K_KP] * (theta_d - theta_a);
    double tau_a = k[K_I_EFF] * tau_hat + k[K_B_EFF] * dtheta_a + ff_a;
    if (!isfinite(tau_a)) { return 0; }
    /* _output -> motor_output(actuator, τ_a, η v) */
    double w = eta * v;
    if (!isfinite(w)) { return 0; }
    double back_emf = k[K_KB] * w;
    double current = tau_a / k[K_KT];
    int current_limited = fabs(current) > k[K_I_MAX];
    if (current_limited) { current = copysign(k[K_I_MAX], current); }
    double voltage = back_emf + current * k[K_RA];
    int voltage_limited = fabs(voltage) > k[K_V_LIM];
    if (voltage_limited) {
        voltage = copysign(k[K_V_LIM], voltage);
        current = (voltage - back_emf) / k[K_RA];
        if (fabs(current) > k[K_I_MAX]) {
            current = copysign(k[K_I_MAX], current);
            current_limited = 1;
        }
    }
    double torque_a = k[K_KT] * current;
    out->q_d = q_d; out->v_d = v_d; out->a_d = a_d; out->ff = ff; out->tau_a = tau_a;
    out->effort = k[K_GEAR] * torque_a;
    out->current = current;
    out->voltage = voltage;
    out->error = q_d - q;
    out->saturated = current_limited || voltage_limited;
    return 1;
}

static PyObject *hand_over(FastTick *self, PyObject *raw)
{
    self->fallbacks++;
    return PyObject_CallOneArg(self->fallback, raw);
}

/* The rcl publisher whose address pointer_fn() gives (rclpy's handle: it raises once the
 * publisher is destroyed), or NULL with an exception. */
static const rcl_publisher_t *publisher_of(FastTick *self, PyObject *pointer_fn,
                                           const char *what)
{
    PyObject *ptr = PyObject_CallNoArgs(pointer_fn);
    if (ptr == NULL) { return NULL; }
    const rcl_publisher_t *publisher = PyLong_AsVoidPtr(ptr);
    Py_DECREF(ptr);
    if (publisher == NULL || !rcl_publisher_is_valid(publisher)) {
        if (!PyErr_Occurred()) {
            rcl_reset_error();
            PyErr_Format(self->error_type, "the %s publisher is destroyed or invalid", what);
        }
        return NULL;
    }
    return publisher;
}

/* A layout as cdr.py's layout() gives it: its length and segments ((start, end, bytes)
 * each) into l; 0 if it is none this can keep (then no message is of it here). */
static int read_segments(PyObject *length_obj, PyObject *segments, Layout *l)
{
    l->length = -1;
    l->n_segments = 0;
    long long length = PyLong_AsLongLong(length_obj);
    if (length == -1 && PyErr_Occurred()) { PyErr_Clear(); return 0; }
    int fits = PyTuple_Check(segments) && PyTuple_GET_SIZE(segments) <= MAX_SEGMENTS;
    Py_ssize_t used = 0;
    for (Py_ssize_t i = 0; fits && i < PyTuple_GET_SIZE(segments); ++i) {
        PyObject *seg = PyTuple_GET_ITEM(segments, i);
        if (!PyTuple_Check(seg) || PyTuple_GET_SIZE(seg) != 3) { fits = 0; break; }
        Py_ssize_t start = PyLong_AsSsize_t(PyTuple_GET_ITEM(seg, 0));
        PyObject *b = PyTuple_GET_ITEM(seg, 2);
        if (start < 0 || !PyBytes_Check(b) || start + PyBytes_GET_SIZE(b) > length
                || used + PyBytes_GET_SIZE(b) > MAX_SKELETON) {
            PyErr_Clear(); fits = 0; break;
        }
        memcpy(l->skeleton + used, PyBytes_AS_STRING(b), (size_t)PyBytes_GET_SIZE(b));
        l->seg_start[i] = start;
        l->seg_len[i] = PyBytes_GET_SIZE(b);
        used += PyBytes_GET_SIZE(b);
        l->n_segments = (int)i + 1;
    }
    if (!fits || length < 12) { l->n_segments = 0; return 0; } /* 12: CDR header, a stamp */
    l->length = (Py_ssize_t)length;
    return 1;
}

/* buf is a message of layout l (cdr._same_skeleton). */
static int same_layout(const Layout *l, const unsigned char *buf, Py_ssize_t len)
{
    if (l->length < 0 || len != l->length) { return 0; }
    const unsigned char *skeleton = l->skeleton;
    for (int i = 0; i < l->n_segments; ++i) {
        if (memcmp(buf + l->seg_start[i], skeleton, (size_t)l->seg_len[i]) != 0) { return 0; }
        skeleton += l->seg_len[i];
    }
    return 1;
}

/* JointEntryReader.layout() into e: None, or (length, segments, (at_p, at_v, at_e)); 0
 * if it is none this can keep. */
static int parse_entry_layout(PyObject *layout, EntryLayout *e)
{
    e->layout.length = -1;
    if (!PyTuple_Check(layout) || PyTuple_GET_SIZE(layout) != 3
            || !PyTuple_Check(PyTuple_GET_ITEM(layout, 2))
            || PyTuple_GET_SIZE(PyTuple_GET_ITEM(layout, 2)) != 3
            || !read_segments(PyTuple_GET_ITEM(layout, 0), PyTuple_GET_ITEM(layout, 1),
                              &e->layout)) {
        e->layout.length = -1;
        return 0;
    }
    Py_ssize_t length = e->layout.length;
    PyObject *offsets = PyTuple_GET_ITEM(layout, 2);
    for (int i = 0; i < 3; ++i) {
        PyObject *o = PyTuple_GET_ITEM(offsets, i);
        e->at[i] = o == Py_None ? -1 : PyLong_AsSsize_t(o);
        if ((e->at[i] == -1 && PyErr_Occurred()) || e->at[i] + 8 > length) {
            PyErr_Clear();
            e->layout.length = -1;
            return 0;
        }
    }
    return 1;
}

/* What a tick needs of the loop, into s (the GIL held). s->nominal is 0 where a flag of
 * the loop sends every new step to Python: a lost sensor or master, a state listener
 * without the state template, a lockstep wait (or its first tick), a de-energised or
 * latched servo, no layout known. */
static void read_snap(FastTick *self, Snap *s)
{
    const LoopStateObject *loop = self->loop;
    const SetpointBufferObject *buffer = loop->setpoints;
    s->nominal = 0;
    s->js = &self->js;
    s->effort_pub = s->state_pub = NULL;
    s->last_stamp = loop->last_stamp;
    s->sensor_lost = loop->sensor_lost;
    s->state_readers = loop->state_readers != 0;
    s->lockstep = loop->lockstep;
    s->keep = buffer->keep;
    s->n_sp = buffer->n;
    memcpy(s->sp, buffer->sp, (size_t)buffer->n * sizeof(Sp));
    memcpy(s->k, self->k, sizeof s->k);
    if (loop->sensor_lost || loop->master_lost || loop->woken_by_setpoints
            || (s->state_readers && self->state_template == NULL)
            || !loop->energised || loop->latched) {
        return;
    }
    s->nominal = self->js.layout.length >= 0;
}

typedef struct {
    long long t;
    double q, v, e;
    Tick out;
} Decision;

/* What decide() finds a message to be. */
enum { D_PYTHON, D_TICK, D_OLDER, D_RESENT };

/* The message against the node's state s, changing nothing (no Python, no GIL needed):
 * D_TICK with the tick in d; D_OLDER, an older step of the known layout (the Python
 * callback ignores it); D_RESENT, the step ticked last, asked again (it answers with the
 * same command); D_PYTHON, everything else. */
static int decide(const Snap *s, const unsigned char *buf, Py_ssize_t len, Decision *d)
{
    /* --- on_joint_states_raw: this joint's entry at the reader's known offsets --- */
    if (!same_layout(&s->js->layout, buf, len)) { return D_PYTHON; }
    const Py_ssize_t *at = s->js->at;
    if (at[0] < 0 || at[1] < 0) { return D_PYTHON; } /* rejected there */
    int little = buf[1] == 1;
    int32_t sec = (int32_t)read_u32(buf + 4, little);
    uint32_t nanosec = read_u32(buf + 8, little);
    long long t = (long long)sec * 1000000000LL + (long long)nanosec;
    double q = read_f64(buf + at[0], little);
    double v = read_f64(buf + at[1], little);
    double e = at[2] < 0 ? 0.0 : read_f64(buf + at[2], little);
    const double *k = s->k;
    if (s->sensor_lost) { return D_PYTHON; } /* it takes the next reading whatever its stamp */
    if (t < s->last_stamp) { return D_OLDER; }
    if (t == s->last_stamp) { return D_RESENT; }
    if (t < 0 || !s->nominal) { return D_PYTHON; }
    if (s->last_stamp >= 0 && t - s->last_stamp > (long long)k[K_MAX_JUMP_NS]) {
        return D_PYTHON; /* stamped beyond any sim step: Python rejects it */
    }
    if (!(fabs(q) <= k[K_SANE_Q] && fabs(v) <= k[K_SANE_V]) || fabs(v) > k[K_V_MAX]) {
        return D_PYTHON; /* a sensor fault, the over-speed brake */
    }
    /* --- try_tick: the set-point of this step (SetpointBuffer.at) --- */
    const Sp *sp = NULL;
    for (int i = s->n_sp - 1; i >= 0; --i) {
        if (s->sp[i].stamp <= t) { sp = &s->sp[i]; break; }
    }
    if (sp == NULL) { return D_PYTHON; }
    long long expires = sp->stamp + sp->valid_for;
    if (s->lockstep && t >= expires) { return D_PYTHON; } /* the lockstep wait */
    /* _mode_for: TRACK only */
    double age_s = (double)(t - expires) * 1e-9;
    if (age_s > k[K_BRAKE_TIMEOUT] || age_s > k[K_HOLD_TIMEOUT]) { return D_PYTHON; }
    /* Setpoint.desired_at */
    double tau = (double)(t - sp->stamp) * 1e-9;
    double q_d = sp->position + sp->velocity * tau + 0.5 * sp->acceleration * tau * tau;
    double v_d = sp->velocity + sp->acceleration * tau;
    double ff = k[K_USE_FF] != 0.0 ? sp->feedforward : 0.0;
    if (!track(k, q, v, q_d, v_d, sp->acceleration, ff, &d->out)) {
        return D_PYTHON; /* Python holds or raises, as it would */
    }
    d->t = t; d->q = q; d->v = v; d->e = e;
    return D_TICK;
}

static rcl_ret_t publish_bytes(const rcl_publisher_t *publisher, unsigned char *buf,
                               size_t len)
{
    rcl_serialized_message_t msg = rmw_get_zero_initialized_serialized_message();
    msg.buffer = buf;
    msg.buffer_length = msg.buffer_capacity = len;
    msg.allocator = rcutils_get_default_allocator();
    return rcl_publish_serialized_message(publisher, &msg, NULL);
}

/* What emit() failed at (0: nothing). */
enum { E_OK, E_EFFORT, E_STATE };

/* Publish the tick d (self->lock held once attached): the effort command, the writer's
 * bytes with stamp and value patched, kept in self->cmd; where anyone listens, the servo
 * state, ServoState.as_tuple() of a TRACK tick (stamp in seconds, q, v, effort, error,
 * current, voltage, saturated, mode) in the order and arithmetic of the Python tick. */
static int emit(FastTick *self, const rcl_publisher_t *effort_pub,
                const rcl_publisher_t *state_pub, const Decision *d)
{
    unsigned char *c = self->cmd;
    memcpy(c, self->effort_template, (size_t)self->effort_len);
    int32_t c_sec = (int32_t)(d->t / 1000000000LL);
    uint32_t c_ns = (uint32_t)(d->t % 1000000000LL);
    memcpy(c + self->effort_stamp_at, &c_sec, 4);
    memcpy(c + self->effort_stamp_at + 4, &c_ns, 4);
    memcpy(c + self->effort_value_at, &d->out.effort, 8);
    self->has_cmd = 1;
    if (publish_bytes(effort_pub, c, (size_t)self->effort_len) != RCL_RET_OK) {
        return E_EFFORT;
    }
    if (state_pub == NULL) { return E_OK; }
    const Tick *out = &d->out;
    const double values[9] = {(double)d->t * 1e-9, d->q, d->v, out->effort, out->error,
                              out->current, out->voltage, (double)out->saturated,
                              (double)MODE_TRACK};
    unsigned char *buf = self->state_buf;
    memcpy(buf, self->state_template, (size_t)self->state_len);
    memcpy(buf + self->state_data_at, values, sizeof values); /* little-endian, as CDR here */
    if (publish_bytes(state_pub, buf, (size_t)self->state_len) != RCL_RET_OK) {
        return E_STATE;
    }
    self->states++;
    return E_OK;
}

/* The reading and output of the tick just taken, for reading() and output(). */
static void record(FastTick *self, const Decision *d)
{
    self->has_last = 1;
    self->last_t = d->t;
    self->last_q = d->q;
    self->last_v = d->v;
    self->last_e = d->e;
    self->last = d->out;
    self->ticks++;
}

static double monotonic_s(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now); /* time.monotonic() */
    return (double)now.tv_sec + now.tv_nsec * 1e-9;
}

/* What n ticks taken here, the last at last_t with command, leave in the loop state:
 * what the Python tick leaves behind (the GIL held). The reading and the output are kept
 * here, built by reading() / output() when the loop asks (SlaveLoop._take_compiled_tick). */
static void write_ticks(FastTick *self, long long n, long long saturated, long long last_t,
                        PyObject *command)
{
    LoopStateObject *loop = self->loop;
    loop->tick_in_c = 1;
    Py_CLEAR(loop->waiting_since);
    Py_CLEAR(loop->hold_position);
    loop->last_stamp = last_t;
    Py_INCREF(command);
    Py_XSETREF(loop->last_command, command);
    loop->ticks += n;
    loop->saturated_ticks += saturated;
}

static PyObject *FastTick_call(FastTick *self, PyObject *args, PyObject *kwargs)
{
    PyObject *raw;
    if (!PyArg_ParseTuple(args, "O", &raw)) { return NULL; }
    if (!PyBytes_Check(raw) || self->loop == NULL) { return hand_over(self, raw); }
    Snap *s = self->call_snap;
    read_snap(self, s);
    Decision d;
    if (decide(s, (const unsigned char *)PyBytes_AS_STRING(raw), PyBytes_GET_SIZE(raw), &d)
            != D_TICK) {
        return hand_over(self, raw); /* older and re-sent steps too: Python's */
    }
    const rcl_publisher_t *effort_pub = publisher_of(self, self->effort_pointer, "effort");
    if (effort_pub == NULL) { return NULL; }
    const rcl_publisher_t *state_pub = NULL;
    if (s->state_readers && (state_pub = publisher_of(self, self->state_pointer,
                                                      "servo state")) == NULL) {
        return NULL;
    }
    pthread_mutex_lock(&self->lock);
    int failed = emit(self, effort_pub, state_pub, &d);
    if (!failed) { record(self, &d); }
    PyObject *command = failed ? NULL : PyBytes_FromStringAndSize((const char *)self->cmd,
                                                                  self->effort_len);
    pthread_mutex_unlock(&self->lock);
    if (failed) {
        PyErr_Format(self->error_type, "failed to publish the %s: %s",
                     failed == E_EFFORT ? "effort command" : "servo state",
                     rcl_get_error_string().str);
        rcl_reset_error();
        return NULL;
    }
    if (command == NULL) { return NULL; }
    self->loop->last_reading_wall = monotonic_s();
    write_ticks(self, 1, d.out.saturated, d.t, command);
    Py_DECREF(command);
    Py_RETURN_NONE;
}

/* ======================= the tick in Fast DDS's receive thread =======================
 *
 * attach() registers rx_on_message as the /joint_states reader's on-new-message callback
 * (rmw's listener, run in Fast DDS's receive thread). It takes each message and, while
 * armed, decides and ticks on armed_snap, the loop state as resume() read it; a tick,
 * an older step and a re-sent one are done there without Python. Anything else, or any
 * message while disarmed, is kept for Python (take_handoff, keep last: the reader's
 * depth is 1), disarms, and triggers rx_guard so the executor wakes. The executor calls
 * pause() before Python runs any callback of the node (the ticks taken here are then
 * written to the loop state) and resume() after (armed again if the loop is
 * nominal and nothing waits for Python). With the set-point reader too, rx_on_setpoint
 * files each set-point of the master's layout into armed_snap (file_setpoint: what
 * SetpointBuffer.offer does), written to the loop's set-points at pause(); any other, and every
 * one while disarmed, is queued for Python (take_setpoints, in arrival order) and wakes
 * the executor the same way. This thread never takes the GIL; the Python thread holds
 * self->lock only around C code. */

/* Disarm and wake the executor: a message waits for Python. */
static void wake_python(FastTick *self)
{
    self->armed = 0;
    if (self->rx_guard != NULL && rcl_trigger_guard_condition(
            (rcl_guard_condition_t *)self->rx_guard) != RCL_RET_OK) {
        rcl_reset_error();
        self->rx_errors++; /* the executor's next wake (at the latest its cold poll) takes it */
    }
}

/* Copy len bytes into *buf (capacity *cap), growing it: 0 if out of memory. */
static int copy_into(unsigned char **buf, size_t *cap, const unsigned char *src, size_t len)
{
    if (len > *cap) {
        unsigned char *bigger = realloc(*buf, len);
        if (bigger == NULL) { return 0; }
        *buf = bigger;
        *cap = len;
    }
    memcpy(*buf, src, len);
    return 1;
}

static void rx_hand_over(FastTick *self, const unsigned char *buf, size_t len)
{
    if (!copy_into(&self->handoff, &self->handoff_cap, buf, len)) {
        self->armed = 0;
        self->rx_errors++; /* lost, as an overwritten sample */
        return;
    }
    self->handoff_len = len;
    self->has_handoff = 1;
    self->handoffs++;
    wake_python(self);
}

/* A set-point for Python: queued (the oldest dropped if full), and the executor woken. */
static void sp_hand_over(FastTick *self, const unsigned char *buf, size_t len)
{
    Queue *q = &self->sp_queue;
    if (q->count == SP_QUEUE) {
        q->head = (q->head + 1) % SP_QUEUE;
        q->count--;
        self->sp_dropped++;
    }
    int i = (q->head + q->count) % SP_QUEUE;
    if (copy_into(&q->buf[i], &q->cap[i], buf, len)) {
        q->len[i] = len;
        q->count++;
        self->sp_handoffs++;
    } else {
        self->sp_dropped++;
    }
    wake_python(self);
}

/* SlaveLoop.on_setpoint_raw for a set-point of the master's layout, filed into s as
 * SetpointBuffer.offer(sp, s->last_stamp) files it (self->lock held): 1 if done (filed,
 * or a re-sent stamp ignored), 0 for Python: another layout, a value Python rejects
 * (conversions.setpoint_from_fields: non-finite, validity <= 0 or over the bound), one
 * stamped too far ahead or stale (Python says so). Python's on_valid_setpoint then clears
 * master_lost (not set when armed) and tries a tick: armed, every reading has been ticked
 * (read_snap: no lockstep wait), so it would find none. */
static int file_setpoint(FastTick *self, Snap *s, const unsigned char *buf, size_t len)
{
    if (!same_layout(&self->sp_layout, buf, (Py_ssize_t)len)) { return 0; }
    /* little-endian: the skeleton holds the CDR header's encoding */
    Sp sp;
    int32_t sec, d_sec;
    uint32_t nanosec, d_nanosec;
    memcpy(&sec, buf + self->sp_stamp_at, 4);
    memcpy(&nanosec, buf + self->sp_stamp_at + 4, 4);
    memcpy(&d_sec, buf + self->sp_duration_at, 4);
    memcpy(&d_nanosec, buf + self->sp_duration_at + 4, 4);
    sp.stamp = (long long)sec * 1000000000LL + (long long)nanosec;
    sp.valid_for = (long long)d_sec * 1000000000LL + (long long)d_nanosec;
    double *values[4] = {&sp.position, &sp.velocity, &sp.acceleration, &sp.feedforward};
    for (int i = 0; i < 4; ++i) {
        memcpy(values[i], buf + self->sp_values_at[i], 8);
        if (!isfinite(*values[i])) { return 0; }
    }
    const double *k = s->k;
    if (sp.valid_for <= 0 || sp.valid_for > (long long)k[K_MAX_VALID_NS]) { return 0; }
    if (s->last_stamp >= 0 && sp.stamp - s->last_stamp > (long long)k[K_MAX_LEAD_NS]) {
        return 0; /* stamped too far ahead: Python rejects it */
    }
    int n = s->n_sp;
    if (n && sp.stamp < s->sp[n - 1].stamp && sp.stamp + sp.valid_for <= s->last_stamp) {
        return 0; /* SetpointBuffer.is_stale */
    }
    for (int i = 0; i < n; ++i) {
        if (s->sp[i].stamp == sp.stamp) { self->rx_duplicates++; return 1; }
    }
    int i = n;
    while (i && s->sp[i - 1].stamp > sp.stamp) {
        s->sp[i] = s->sp[i - 1];
        --i;
    }
    s->sp[i] = sp;
    if (++n > s->keep) { /* del items[:-keep] */
        memmove(s->sp, s->sp + (n - s->keep), (size_t)s->keep * sizeof(Sp));
        n = s->keep;
    }
    s->n_sp = n;
    self->sp_filed = 1;
    self->rx_filed++;
    return 1;
}

static void rx_handle_setpoint(FastTick *self, const unsigned char *buf, size_t len)
{
    if (!(self->armed && file_setpoint(self, self->armed_snap, buf, len))) {
        sp_hand_over(self, buf, len); /* disarmed too: Python files it, in order */
    }
}

/* One message in the receive thread (self->lock held). */
static void rx_handle(FastTick *self, const unsigned char *buf, size_t len)
{
    if (self->armed) {
        Snap *s = self->armed_snap;
        Decision d;
        int what = decide(s, buf, (Py_ssize_t)len, &d);
        if (what == D_TICK) {
            if (emit(self, s->effort_pub, s->state_readers ? s->state_pub : NULL, &d) == E_OK) {
                record(self, &d);
                s->last_stamp = d.t;
                self->pending_ticks++;
                self->pending_sat += d.out.saturated;
                self->pending_wall = 1;
                self->wall = monotonic_s();
                self->rx_ticks++;
                return;
            }
            rcl_reset_error();
            self->rx_errors++; /* Python ticks it again, and says what fails */
        } else if (what == D_OLDER) {
            self->rx_older++;
            return;
        } else if (what == D_RESENT && self->has_cmd) {
            self->pending_wall = 1; /* a re-sent step is sensor data too (node.py) */
            self->wall = monotonic_s();
            if (publish_bytes(s->effort_pub, self->cmd, (size_t)self->effort_len)
                    == RCL_RET_OK) {
                self->rx_resends++;
                return;
            }
            rcl_reset_error();
            self->rx_errors++;
        }
    }
    rx_hand_over(self, buf, len);
}

/* Take what the reader has (at most 64 at a time: rmw calls again for the rest) and handle
 * each, self->lock held. */
static void rx_take(FastTick *self, const rcl_subscription_t *const *sub,
                    rcl_serialized_message_t *msg, PyObject *const *writers,
                    void (*handle)(FastTick *, const unsigned char *, size_t))
{
    pthread_mutex_lock(&self->lock);
    for (int i = 0; i < 64 && self->attached && *sub != NULL; ++i) {
        rmw_message_info_t info = rmw_get_zero_initialized_message_info();
        rcl_ret_t ret = rcl_take_serialized_message(*sub, msg, &info, NULL);
        if (ret != RCL_RET_OK) {
            if (ret != RCL_RET_SUBSCRIPTION_TAKE_FAILED) {
                rcl_reset_error();
                self->rx_errors++;
            }
            break;
        }
        if (*writers != NULL && !writers_api->admit(*writers, info.publisher_gid.data)) {
            continue; /* a foreign writer's sample: dropped, counted in the WriterSet */
        }
        handle(self, msg->buffer, msg->buffer_length);
    }
    pthread_mutex_unlock(&self->lock);
}

static void rx_on_message(const void *user_data, size_t number_of_events)
{
    FastTick *self = (FastTick *)user_data;
    (void)number_of_events;
    rx_take(self, &self->rx_sub, &self->rx_msg, &self->rx_writers, rx_handle);
}

static void rx_on_setpoint(const void *user_data, size_t number_of_events)
{
    FastTick *self = (FastTick *)user_data;
    (void)number_of_events;
    rx_take(self, &self->sp_sub, &self->sp_msg, &self->sp_writers, rx_handle_setpoint);
}

/* SetpointWriter.layout(): (length, segments, stamp_at, values_at, duration_at), into
 * self; where it cannot be read every set-point goes to Python. */
static void read_setpoint_layout(FastTick *self, PyObject *layout)
{
    Layout *l = &self->sp_layout;
    l->length = -1;
    if (layout == NULL || !PyTuple_Check(layout) || PyTuple_GET_SIZE(layout) != 5
            || !read_segments(PyTuple_GET_ITEM(layout, 0), PyTuple_GET_ITEM(layout, 1), l)) {
        l->length = -1;
        return;
    }
    Py_ssize_t at[6] = {-1, -1, -1, -1, -1, -1}; /* stamp, four values, duration */
    PyObject *seq = PySequence_Fast(PyTuple_GET_ITEM(layout, 3), "values_at");
    int ok = seq != NULL && PySequence_Fast_GET_SIZE(seq) == 4;
    for (int i = 0; ok && i < 4; ++i) {
        at[1 + i] = PyLong_AsSsize_t(PySequence_Fast_GET_ITEM(seq, i));
    }
    Py_XDECREF(seq);
    if (ok) {
        at[0] = PyLong_AsSsize_t(PyTuple_GET_ITEM(layout, 2));
        at[5] = PyLong_AsSsize_t(PyTuple_GET_ITEM(layout, 4));
    }
    for (int i = 0; ok && i < 6; ++i) { ok = at[i] >= 0 && at[i] + 8 <= l->length; }
    if (PyErr_Occurred()) { PyErr_Clear(); ok = 0; }
    if (!ok) { l->length = -1; return; }
    self->sp_stamp_at = at[0];
    memcpy(self->sp_values_at, at + 1, sizeof self->sp_values_at);
    self->sp_duration_at = at[5];
}

static PyObject *FastTick_attach(FastTick *self, PyObject *args)
{
    PyObject *sub_ptr, *guard_ptr, *sp_ptr = Py_None, *rx_w = Py_None, *sp_w = Py_None;
    PyObject *rx_writers, *sp_writers;
    if (!PyArg_ParseTuple(args, "OO|OOO", &sub_ptr, &guard_ptr, &sp_ptr, &rx_w, &sp_w)
            || !writerset_arg(writers_api, rx_w, &rx_writers)
            || !writerset_arg(writers_api, sp_w, &sp_writers)) {
        return NULL;
    }
    if (self->attached) { Py_RETURN_TRUE; }
    const rcl_subscription_t *sub = PyLong_AsVoidPtr(sub_ptr);
    const rcl_guard_condition_t *guard = PyLong_AsVoidPtr(guard_ptr);
    const rcl_subscription_t *sp_sub = sp_ptr == Py_None ? NULL : PyLong_AsVoidPtr(sp_ptr);
    if (PyErr_Occurred()) { return NULL; }
    if (sub == NULL || guard == NULL || !rcl_subscription_is_valid(sub)
            || (sp_ptr != Py_None && (sp_sub == NULL || !rcl_subscription_is_valid(sp_sub)))
            || self->loop == NULL) {
        rcl_reset_error();
        PyErr_SetString(PyExc_ValueError, "attach() needs valid subscriptions and guard, "
                        "after FastTick()");
        return NULL;
    }
    rcutils_allocator_t alloc = rcutils_get_default_allocator();
    rcl_serialized_message_t msg = rmw_get_zero_initialized_serialized_message();
    rcl_serialized_message_t sp_msg = rmw_get_zero_initialized_serialized_message();
    if (rmw_serialized_message_init(&msg, 1024, &alloc) != RMW_RET_OK
            || rmw_serialized_message_init(&sp_msg, 256, &alloc) != RMW_RET_OK) {
        rcl_reset_error();
        if (msg.buffer != NULL && rmw_serialized_message_fini(&msg) != RMW_RET_OK) {
            rcl_reset_error();
        }
        return PyErr_NoMemory();
    }
    pthread_mutex_lock(&self->lock);
    self->rx_msg = msg;
    self->sp_msg = sp_msg;
    self->rx_sub = sub;
    self->sp_sub = sp_sub;
    self->rx_guard = guard;
    Py_XSETREF(self->rx_writers, Py_XNewRef(rx_writers));
    Py_XSETREF(self->sp_writers, Py_XNewRef(sp_writers));
    self->armed = 0;
    self->attached = 1; /* before the callbacks: rmw calls them at once for waiting messages */
    pthread_mutex_unlock(&self->lock);
    Py_INCREF(self); /* rmw holds a pointer to self until detach() */
    int ok = rcl_subscription_set_on_new_message_callback(sub, rx_on_message, self)
             == RCL_RET_OK;
    if (ok && sp_sub != NULL && rcl_subscription_set_on_new_message_callback(
            sp_sub, rx_on_setpoint, self) != RCL_RET_OK) {
        ok = 0;
        rcl_reset_error();
        rcl_ret_t ret;
        Py_BEGIN_ALLOW_THREADS
        ret = rcl_subscription_set_on_new_message_callback(sub, NULL, NULL);
        Py_END_ALLOW_THREADS
        if (ret != RCL_RET_OK) { rcl_reset_error(); }
    }
    if (!ok) {
        rcl_reset_error();
        pthread_mutex_lock(&self->lock);
        self->attached = 0;
        self->rx_sub = self->sp_sub = NULL;
        self->rx_guard = NULL;
        pthread_mutex_unlock(&self->lock);
        if (rmw_serialized_message_fini(&self->rx_msg) != RMW_RET_OK) { rcl_reset_error(); }
        if (rmw_serialized_message_fini(&self->sp_msg) != RMW_RET_OK) { rcl_reset_error(); }
        Py_DECREF(self);
        Py_RETURN_FALSE; /* this rmw cannot: the executor takes the messages */
    }
    Py_RETURN_TRUE;
}

static PyObject *FastTick_detach(FastTick *self, PyObject *unused)
{
    if (!self->attached) { Py_RETURN_NONE; }
    rcl_ret_t ret = RCL_RET_OK, sp_ret = RCL_RET_OK;
    const rcl_subscription_t *sub = self->rx_sub, *sp_sub = self->sp_sub;
    /* rmw waits for a callback under way; that callback needs self->lock, never the GIL */
    Py_BEGIN_ALLOW_THREADS
    if (sp_sub != NULL) { sp_ret = rcl_subscription_set_on_new_message_callback(sp_sub, NULL,
                                                                                 NULL); }
    ret = rcl_subscription_set_on_new_message_callback(sub, NULL, NULL);
    Py_END_ALLOW_THREADS
    if (ret != RCL_RET_OK || sp_ret != RCL_RET_OK) { rcl_reset_error(); }
    pthread_mutex_lock(&self->lock);
    self->attached = 0;
    self->armed = 0;
    self->rx_sub = self->sp_sub = NULL;
    self->rx_guard = NULL;
    PyObject *rx_writers = self->rx_writers, *sp_writers = self->sp_writers;
    self->rx_writers = self->sp_writers = NULL;
    pthread_mutex_unlock(&self->lock);
    Py_XDECREF(rx_writers);
    Py_XDECREF(sp_writers);
    if (rmw_serialized_message_fini(&self->rx_msg) != RMW_RET_OK) { rcl_reset_error(); }
    if (rmw_serialized_message_fini(&self->sp_msg) != RMW_RET_OK) { rcl_reset_error(); }
    Py_DECREF(self);
    Py_RETURN_NONE;
}

static PyObject *FastTick_pause(FastTick *self, PyObject *unused)
{
    if (self->loop == NULL) { return PyLong_FromLong(0); }
    pthread_mutex_lock(&self->lock);
    self->armed = 0;
    long long n = self->pending_ticks, sat = self->pending_sat, last_t = self->last_t;
    int wall_changed = self->pending_wall;
    double wall = self->wall;
    PyObject *command = n ? PyBytes_FromStringAndSize((const char *)self->cmd,
                                                      self->effort_len) : NULL;
    self->pending_ticks = self->pending_sat = 0;
    self->pending_wall = 0;
    int filed = self->sp_filed, n_sp = self->armed_snap->n_sp;
    Sp sps[MAX_SETPOINTS];
    if (filed) { memcpy(sps, self->armed_snap->sp, (size_t)n_sp * sizeof(Sp)); }
    self->sp_filed = 0;
    pthread_mutex_unlock(&self->lock);
    /* --- the ticks taken in the receive thread, as FastTick_call leaves them --- */
    if (wall_changed) { self->loop->last_reading_wall = wall; }
    if (n) {
        if (command == NULL) { return NULL; }
        write_ticks(self, n, sat, last_t, command);
        Py_DECREF(command);
    }
    if (filed) { setpoint_buffer_replace(self->loop->setpoints, sps, n_sp); }
    return PyLong_FromLongLong(n);
}

static PyObject *FastTick_resume(FastTick *self, PyObject *unused)
{
    if (self->loop == NULL) { Py_RETURN_FALSE; }
    Snap *s = self->next_snap;
    read_snap(self, s);
    if (!s->nominal) { Py_RETURN_FALSE; }
    s->effort_pub = publisher_of(self, self->effort_pointer, "effort");
    if (s->effort_pub != NULL && s->state_readers) {
        s->state_pub = publisher_of(self, self->state_pointer, "servo state");
    }
    if (s->effort_pub == NULL || (s->state_readers && s->state_pub == NULL)) {
        PyErr_Clear(); /* the Python callback will say so at the next message */
        Py_RETURN_FALSE;
    }
    PyObject *command = self->loop->last_command ? self->loop->last_command : Py_None;
    Py_INCREF(command);
    int has_cmd = PyBytes_Check(command) && PyBytes_GET_SIZE(command) == self->effort_len;
    pthread_mutex_lock(&self->lock);
    /* sp_filed: resumed again without a pause, the set-points filed are not the node's yet */
    int arm = !self->has_handoff && self->sp_queue.count == 0 && !self->sp_filed;
    if (arm) {
        self->next_snap = self->armed_snap;
        self->armed_snap = s;
        if (has_cmd) {
            memcpy(self->cmd, PyBytes_AS_STRING(command), (size_t)self->effort_len);
        }
        self->has_cmd = has_cmd;
        self->armed = 1;
    }
    pthread_mutex_unlock(&self->lock);
    Py_DECREF(command);
    return PyBool_FromLong(arm);
}

static PyObject *FastTick_take_handoff(FastTick *self, PyObject *unused)
{
    pthread_mutex_lock(&self->lock);
    PyObject *raw = NULL;
    int had = self->has_handoff;
    if (had) {
        raw = PyBytes_FromStringAndSize((const char *)self->handoff,
                                        (Py_ssize_t)self->handoff_len);
        self->has_handoff = 0;
    }
    pthread_mutex_unlock(&self->lock);
    if (!had) { Py_RETURN_NONE; }
    return raw;
}

static void queue_free(Queue *q)
{
    for (int i = 0; i < SP_QUEUE; ++i) { free(q->buf[i]); }
    memset(q, 0, sizeof *q);
}

static PyObject *FastTick_take_setpoints(FastTick *self, PyObject *unused)
{
    Queue q;
    pthread_mutex_lock(&self->lock);
    q = self->sp_queue; /* its buffers are this call's now */
    memset(&self->sp_queue, 0, sizeof self->sp_queue);
    pthread_mutex_unlock(&self->lock);
    PyObject *list = PyList_New(q.count);
    for (int k = 0; list != NULL && k < q.count; ++k) {
        int i = (q.head + k) % SP_QUEUE;
        PyObject *raw = PyBytes_FromStringAndSize((const char *)q.buf[i], (Py_ssize_t)q.len[i]);
        if (raw == NULL) { Py_CLEAR(list); break; }
        PyList_SET_ITEM(list, k, raw);
    }
    queue_free(&q);
    return list;
}

/* What the receive thread does with the message arg, handled by handle (for the tests). */
static PyObject *offer_to(FastTick *self, PyObject *arg,
                          void (*handle)(FastTick *, const unsigned char *, size_t))
{
    if (!PyBytes_Check(arg)) {
        PyErr_SetString(PyExc_TypeError, "offer() and offer_setpoint() take bytes");
        return NULL;
    }
    pthread_mutex_lock(&self->lock);
    handle(self, (const unsigned char *)PyBytes_AS_STRING(arg), (size_t)PyBytes_GET_SIZE(arg));
    pthread_mutex_unlock(&self->lock);
    Py_RETURN_NONE;
}

static PyObject *FastTick_offer_setpoint(FastTick *self, PyObject *arg)
{
    return offer_to(self, arg, rx_handle_setpoint);
}

static PyObject *FastTick_offer(FastTick *self, PyObject *arg)
{
    return offer_to(self, arg, rx_handle);
}

static int FastTick_init(FastTick *self, PyObject *args, PyObject *kwargs)
{
    static char *names[] = {"loop", "fallback", "constants", "make_reading", "make_output",
                            "error_type", "effort_template", "stamp_at", "value_at",
                            "effort_pointer", "state_pointer", "setpoint_layout", NULL};
    PyObject *loop, *fallback, *constants, *make_reading, *make_output, *error_type;
    PyObject *effort_pointer, *state_pointer, *setpoint_layout;
    Py_buffer tmpl;
    Py_ssize_t stamp_at, value_at;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "O!OO!OOOy*nnOOO", names, &LoopStateType,
                                     &loop, &fallback, &PyTuple_Type, &constants,
                                     &make_reading, &make_output, &error_type, &tmpl,
                                     &stamp_at, &value_at, &effort_pointer, &state_pointer,
                                     &setpoint_layout)) {
        return -1;
    }
    if (self->attached) {
        PyBuffer_Release(&tmpl);
        PyErr_SetString(PyExc_RuntimeError, "FastTick.__init__ while attached");
        return -1;
    }
    if (stamp_at < 0 || stamp_at + 8 > tmpl.len || value_at < 0 || value_at + 8 > tmpl.len) {
        PyBuffer_Release(&tmpl);
        PyErr_SetString(PyExc_ValueError, "offsets outside the effort template");
        return -1;
    }
    if (PyTuple_GET_SIZE(constants) != K_COUNT) {
        PyBuffer_Release(&tmpl);
        PyErr_Format(PyExc_ValueError, "the servo's constants are %d floats", K_COUNT);
        return -1;
    }
    double k[K_COUNT];
    for (int i = 0; i < K_COUNT; ++i) {
        k[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(constants, i));
        if (k[i] == -1.0 && PyErr_Occurred()) { PyBuffer_Release(&tmpl); return -1; }
    }
    memcpy(self->k, k, sizeof k);
    PyMem_Free(self->effort_template); /* __init__ called again */
    self->effort_template = PyMem_Malloc((size_t)tmpl.len);
    if (self->effort_template == NULL) { PyBuffer_Release(&tmpl); PyErr_NoMemory(); return -1; }
    memcpy(self->effort_template, tmpl.buf, (size_t)tmpl.len);
    unsigned char *cmd = PyMem_Malloc((size_t)tmpl.len);
    if (cmd == NULL) { PyBuffer_Release(&tmpl); PyErr_NoMemory(); return -1; }
    pthread_mutex_lock(&self->lock);
    PyMem_Free(self->cmd);
    self->cmd = cmd;
    self->has_cmd = 0;
    self->js.layout.length = -1;
    pthread_mutex_unlock(&self->lock);
    self->effort_len = tmpl.len;
    self->effort_stamp_at = stamp_at;
    self->effort_value_at = value_at;
    PyBuffer_Release(&tmpl);
#define KEEP(field, value) Py_INCREF(value); Py_XSETREF(self->field, value)
    KEEP(fallback, fallback); KEEP(make_reading, make_reading); KEEP(make_output, make_output);
    KEEP(error_type, error_type); KEEP(effort_pointer, effort_pointer);
    KEEP(state_pointer, state_pointer);
#undef KEEP
    Py_INCREF(loop);
    Py_XSETREF(self->loop, (LoopStateObject *)loop);
    read_setpoint_layout(self, setpoint_layout);
    return 0;
}

static PyObject *FastTick_set_layout(FastTick *self, PyObject *layout)
{
    EntryLayout e;
    parse_entry_layout(layout, &e);
    pthread_mutex_lock(&self->lock);
    self->armed = 0; /* the receive thread reads it: it is paused while Python runs */
    self->js = e;
    pthread_mutex_unlock(&self->lock);
    Py_RETURN_NONE;
}

static PyObject *FastTick_new(PyTypeObject *type, PyObject *args, PyObject *kwargs)
{
    FastTick *self = (FastTick *)PyType_GenericNew(type, args, kwargs);
    if (self == NULL) { return NULL; }
    pthread_mutex_init(&self->lock, NULL);
    self->rx_msg = rmw_get_zero_initialized_serialized_message();
    self->armed_snap = PyMem_Calloc(1, sizeof(Snap));
    self->next_snap = PyMem_Calloc(1, sizeof(Snap));
    self->call_snap = PyMem_Calloc(1, sizeof(Snap));
    self->sp_layout.length = -1;
    self->js.layout.length = -1;
    self->sp_msg = rmw_get_zero_initialized_serialized_message();
    if (!self->armed_snap || !self->next_snap || !self->call_snap) {
        Py_DECREF(self);
        return PyErr_NoMemory();
    }
    return (PyObject *)self;
}

static int FastTick_clear(FastTick *self);

static void FastTick_dealloc(FastTick *self)
{
    PyObject_GC_UnTrack(self); /* attached, rmw would hold a reference: never here then */
    PyMem_Free(self->armed_snap);
    PyMem_Free(self->next_snap);
    PyMem_Free(self->call_snap);
    PyMem_Free(self->cmd);
    free(self->handoff);
    queue_free(&self->sp_queue);
    pthread_mutex_destroy(&self->lock);
    FastTick_clear(self);
    PyMem_Free(self->effort_template);
    PyMem_Free(self->state_template);
    PyMem_Free(self->state_buf);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int FastTick_traverse(FastTick *self, visitproc visit, void *arg)
{
    Py_VISIT(self->loop); Py_VISIT(self->fallback); Py_VISIT(self->make_reading);
    Py_VISIT(self->make_output); Py_VISIT(self->error_type); Py_VISIT(self->effort_pointer);
    Py_VISIT(self->state_pointer);
    return 0;
}

static int FastTick_clear(FastTick *self)
{
    Py_CLEAR(self->loop); Py_CLEAR(self->fallback); Py_CLEAR(self->make_reading);
    Py_CLEAR(self->make_output); Py_CLEAR(self->error_type); Py_CLEAR(self->effort_pointer);
    Py_CLEAR(self->state_pointer);
    if (!self->attached) { Py_CLEAR(self->rx_writers); Py_CLEAR(self->sp_writers); }
    return 0;
}

static PyObject *FastTick_get_ticks(FastTick *self, void *closure)
{
    return PyLong_FromLongLong(self->ticks);
}

static PyObject *FastTick_get_fallbacks(FastTick *self, void *closure)
{
    return PyLong_FromLongLong(self->fallbacks);
}

static PyObject *FastTick_reading(FastTick *self, PyObject *unused)
{
    pthread_mutex_lock(&self->lock);
    int has = self->has_last;
    long long t = self->last_t;
    double q = self->last_q, v = self->last_v, e = self->last_e;
    pthread_mutex_unlock(&self->lock);
    if (!has) { Py_RETURN_NONE; }
    return PyObject_CallFunction(self->make_reading, "Lddd", t, q, v, e);
}

static PyObject *FastTick_output(FastTick *self, PyObject *unused)
{
    pthread_mutex_lock(&self->lock);
    int has = self->has_last;
    long long t = self->last_t;
    double q = self->last_q, v = self->last_v;
    Tick last = self->last;
    pthread_mutex_unlock(&self->lock);
    if (!has) { Py_RETURN_NONE; }
    return PyObject_CallFunction(self->make_output, "Lddddddi", t, q, v, last.effort,
                                 last.error, last.current, last.voltage, last.saturated);
}

static PyObject *FastTick_set_state_template(FastTick *self, PyObject *args)
{
    Py_buffer tmpl;
    Py_ssize_t data_at;
    if (PyTuple_GET_SIZE(args) == 1 && PyTuple_GET_ITEM(args, 0) == Py_None) {
        pthread_mutex_lock(&self->lock);
        PyMem_Free(self->state_template); /* None: Python publishes the state again */
        PyMem_Free(self->state_buf);
        self->state_template = self->state_buf = NULL;
        pthread_mutex_unlock(&self->lock);
        Py_RETURN_NONE;
    }
    if (!PyArg_ParseTuple(args, "y*n", &tmpl, &data_at)) { return NULL; }
    if (data_at < 0 || data_at + 9 * 8 != tmpl.len) {
        PyBuffer_Release(&tmpl);
        PyErr_SetString(PyExc_ValueError, "nine float64 values must end the state template");
        return NULL;
    }
    unsigned char *copy = PyMem_Malloc((size_t)tmpl.len);
    unsigned char *buf = PyMem_Malloc((size_t)tmpl.len);
    if (copy == NULL || buf == NULL) {
        PyMem_Free(copy); PyMem_Free(buf); PyBuffer_Release(&tmpl);
        return PyErr_NoMemory();
    }
    memcpy(copy, tmpl.buf, (size_t)tmpl.len);
    pthread_mutex_lock(&self->lock);
    PyMem_Free(self->state_template);
    PyMem_Free(self->state_buf);
    self->state_template = copy;
    self->state_buf = buf;
    self->state_len = tmpl.len;
    self->state_data_at = data_at;
    pthread_mutex_unlock(&self->lock);
    PyBuffer_Release(&tmpl);
    Py_RETURN_NONE;
}

static PyObject *FastTick_get_states(FastTick *self, void *closure)
{
    return PyLong_FromLongLong(self->states);
}

static PyObject *FastTick_get_rx_counts(FastTick *self, void *closure)
{
    pthread_mutex_lock(&self->lock);
    long long c[5] = {self->rx_ticks, self->rx_resends, self->rx_older, self->handoffs,
                      self->rx_errors};
    pthread_mutex_unlock(&self->lock);
    return Py_BuildValue("(LLLLL)", c[0], c[1], c[2], c[3], c[4]);
}

static PyObject *FastTick_get_rx_setpoint_counts(FastTick *self, void *closure)
{
    pthread_mutex_lock(&self->lock);
    long long c[4] = {self->rx_filed, self->rx_duplicates, self->sp_handoffs,
                      self->sp_dropped};
    pthread_mutex_unlock(&self->lock);
    return Py_BuildValue("(LLLL)", c[0], c[1], c[2], c[3]);
}

static PyObject *FastTick_get_armed(FastTick *self, void *closure)
{
    return PyBool_FromLong(self->armed);
}

static PyObject *FastTick_get_attached(FastTick *self, void *closure)
{
    return PyBool_FromLong(self->attached);
}

static PyMethodDef FastTick_methods[] = {
    {"set_layout", (PyCFunction)FastTick_set_layout, METH_O,
     "set_layout(layout): the /joint_states layout JointEntryReader.layout() gives (None: "
     "none known, every message goes to Python)."},
    {"set_state_template", (PyCFunction)FastTick_set_state_template, METH_VARARGS,
     "set_state_template(template, data_at): publish the servo state here too (the "
     "Float64MultiArrayWriter's bytes, its nine values at data_at); "
     "set_state_template(None): hand such ticks to Python again."},
    {"reading", (PyCFunction)FastTick_reading, METH_NOARGS,
     "The JointReading of the last tick taken here (None before one)."},
    {"output", (PyCFunction)FastTick_output, METH_NOARGS,
     "The ServoOutput of the last tick taken here (None before one)."},
    {"attach", (PyCFunction)FastTick_attach, METH_VARARGS,
     "attach(subscription_pointer, guard_pointer[, setpoint_subscription_pointer]): take "
     "/joint_states (and the set-points) in Fast DDS's receive thread (rmw's "
     "on-new-message callback); False where rmw cannot."},
    {"detach", (PyCFunction)FastTick_detach, METH_NOARGS,
     "Stop taking messages in the receive thread (waits for a callback under way)."},
    {"pause", (PyCFunction)FastTick_pause, METH_NOARGS,
     "Disarm, and write the ticks taken in the receive thread to the node; their number."},
    {"resume", (PyCFunction)FastTick_resume, METH_NOARGS,
     "Read the node's state and arm, if it is nominal and no message waits for Python."},
    {"take_handoff", (PyCFunction)FastTick_take_handoff, METH_NOARGS,
     "The /joint_states message kept for Python (bytes), or None."},
    {"take_setpoints", (PyCFunction)FastTick_take_setpoints, METH_NOARGS,
     "The set-points kept for Python, oldest first (a list of bytes)."},
    {"offer_setpoint", (PyCFunction)FastTick_offer_setpoint, METH_O,
     "offer_setpoint(raw): what the receive thread does with a set-point (for the tests)."},
    {"offer", (PyCFunction)FastTick_offer, METH_O,
     "offer(raw): what the receive thread does with a message (for the tests)."},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef FastTick_getset[] = {
    {"ticks", (getter)FastTick_get_ticks, NULL, "ticks computed here", NULL},
    {"fallbacks", (getter)FastTick_get_fallbacks, NULL, "messages handed to Python", NULL},
    {"states", (getter)FastTick_get_states, NULL, "servo states published here", NULL},
    {"rx_counts", (getter)FastTick_get_rx_counts, NULL,
     "receive thread: (ticks, re-sent answers, older steps ignored, handed to Python, "
     "errors)", NULL},
    {"rx_setpoint_counts", (getter)FastTick_get_rx_setpoint_counts, NULL,
     "receive thread: set-points (filed, re-sent stamps ignored, handed to Python, dropped)",
     NULL},
    {"armed", (getter)FastTick_get_armed, NULL, "the receive thread ticks now", NULL},
    {"attached", (getter)FastTick_get_attached, NULL, "attach() registered it", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject FastTickType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "joint_slave._fasttick.FastTick",
    .tp_basicsize = sizeof(FastTick),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_BASETYPE,
    .tp_doc = "FastTick(loop, fallback, constants, make_reading, make_output, error_type, "
              "effort_template, stamp_at, value_at, effort_pointer, state_pointer, "
              "setpoint_layout): a slave's /joint_states callback (fast_tick.py).",
    .tp_new = FastTick_new,
    .tp_init = (initproc)FastTick_init,
    .tp_dealloc = (destructor)FastTick_dealloc,
    .tp_traverse = (traverseproc)FastTick_traverse,
    .tp_clear = (inquiry)FastTick_clear,
    .tp_call = (ternaryfunc)FastTick_call,
    .tp_getset = FastTick_getset,
    .tp_methods = FastTick_methods,
};

static PyObject *bind_writers(PyObject *self, PyObject *arg)
{
    if (!writerset_bind(&writers_api, arg)) { return NULL; }
    Py_RETURN_NONE;
}

static PyMethodDef module_methods[] = {
    {"bind_writers", bind_writers, METH_O,
     "bind_writers(api): the WriterSet type and check attach() uses (lower_body_runtime's "
     "_writers.API)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_fasttick", "A slave's nominal servo tick in C (fast_tick.py).",
    -1, module_methods,
};

PyMODINIT_FUNC PyInit__fasttick(void)
{
    if (PyType_Ready(&FastTickType) < 0 || PyType_Ready(&LoopStateType) < 0
            || PyType_Ready(&SetpointBufferType) < 0) {
        return NULL;
    }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) { return NULL; }
    if (PyModule_AddObjectRef(m, "FastTick", (PyObject *)&FastTickType) < 0
            || PyModule_AddObjectRef(m, "LoopState", (PyObject *)&LoopStateType) < 0
            || PyModule_AddObjectRef(m, "SetpointBuffer", (PyObject *)&SetpointBufferType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
