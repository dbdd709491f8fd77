/*
 * A slave's nominal servo tick in C: the /joint_states callback for the one case that runs
 * at 1 kHz (issue 6). See fast_tick.py for what it is, when it applies and how it is tested.
 *
 * The reference is Python: SlaveNode._on_joint_states_raw -> _try_tick ->
 * JointServo.update (TRACK) -> ppd_torque (Eq. 26, 30) -> motor_output (Eq. 21-24). This
 * file repeats exactly that arithmetic, operation by operation and in the same order (IEEE
 * doubles, no contraction into FMA: -ffp-contract=off), so that its effort is bit-identical
 * to the Python tick's; the tests compare the two on random and boundary inputs. Everything
 * that is not the nominal case (another message layout, a re-sent or older step, no
 * set-point or one that is due in lockstep, a stale one, an absurd or over-speed reading,
 * a non-finite value anywhere, a latched or de-energised servo, a lost sensor or master,
 * a listener on the state topic) goes to the Python callback untouched, before anything is
 * changed. The node's state is the node's: this reads it and, after a tick, writes what the
 * Python tick writes, through the same attributes, except the reading and the output,
 * which the node builds from here when it needs them (SlaveNode._take_c_tick).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

#include <rcl/error_handling.h>
#include <rcl/publisher.h>
#include <rcutils/allocator.h>
#include <rmw/serialized_message.h>

/* The servo's constants, as fast_tick.constants() returns them (order matters). */
enum {
    K_ETA, K_I_EFF, K_B_EFF, K_Q_MIN, K_Q_MAX, K_V_MAX, K_A_MAX, K_PEAK, K_USE_FF, K_KP, K_KD,
    K_HOLD_TIMEOUT, K_BRAKE_TIMEOUT, K_KT, K_RA, K_I_MAX, K_V_LIM, K_KB, K_GEAR, K_SANE_Q,
    K_SANE_V, K_COUNT
};

typedef struct {
    double q_d, v_d, a_d, ff, tau_a, effort, current, voltage, error;
    int saturated;
} Tick;

typedef struct {
    PyObject_HEAD
    PyObject *node;         /* the SlaveNode */
    PyObject *fallback;     /* its Python callback, bytes -> None */
    PyObject *constants_fn; /* servo -> tuple of K_COUNT floats */
    PyObject *make_reading; /* JointReading */
    PyObject *make_output;  /* (t, q, v, effort, error, current, voltage, saturated) ->
                               ServoOutput of a TRACK tick */
    PyObject *error_type;   /* rclpy's RCLError */
    PyObject *servo_key;    /* (servo, servo.config) the constants were read for */
    double k[K_COUNT];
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
} FastTick;

static PyObject *s_last_stamp, *s_last_command, *s_sensor_lost, *s_master_lost,
    *s_state_readers, *s_woken, *s_lockstep, *s_servo, *s_setpoints, *s_reader, *s_items,
    *s_length, *s_segments, *s_known, *s_energised, *s_latched, *s_config, *s_stamp_ns,
    *s_position, *s_velocity, *s_acceleration, *s_feedforward, *s_valid_for, *s_pub_effort,
    *s_handle_attr, *s_pointer, *s_waiting, *s_hold, *s_ticks,
    *s_saturated_ticks, *s_last_wall, *s_tick_in_c, *s_pub_state;

/* ServoMode.TRACK (servo.py): the only mode a tick taken here is in. */
#define MODE_TRACK 1

static int intern_all(void)
{
#define I(var, text) if (!(var = PyUnicode_InternFromString(text))) return -1
    I(s_last_stamp, "_last_stamp"); I(s_last_command, "_last_command");
    I(s_sensor_lost, "sensor_lost"); I(s_master_lost, "_master_lost");
    I(s_state_readers, "_state_readers"); I(s_woken, "_woken_by_setpoints");
    I(s_lockstep, "lockstep"); I(s_servo, "servo"); I(s_setpoints, "_setpoints");
    I(s_reader, "_joint_states_reader"); I(s_items, "items"); I(s_length, "_length");
    I(s_segments, "_segments"); I(s_known, "_known"); I(s_energised, "energised");
    I(s_latched, "latched"); I(s_config, "config"); I(s_stamp_ns, "stamp_ns");
    I(s_position, "position_rad"); I(s_velocity, "velocity_rad_s");
    I(s_acceleration, "acceleration_rad_s2"); I(s_feedforward, "feedforward_nm");
    I(s_valid_for, "valid_for_ns"); I(s_pub_effort, "pub_effort");
    I(s_handle_attr, "_Publisher__publisher"); I(s_pointer, "pointer");
    I(s_waiting, "_waiting_since"); I(s_hold, "_hold_position"); I(s_ticks, "ticks");
    I(s_saturated_ticks, "saturated_ticks"); I(s_last_wall, "_last_reading_wall");
    I(s_tick_in_c, "_tick_in_c"); I(s_pub_state, "pub_state");
#undef I
    return 0;
}

/* Python's max(x, y) and min(x, y) for two floats: the first unless the second is
 * strictly greater (smaller). Not fmax/fmin, which may differ on signed zeros. */
static inline double py_max(double x, double y) { return y > x ? y : x; }
static inline double py_min(double x, double y) { return y < x ? y : x; }

static double get_double(PyObject *obj, PyObject *name, int *ok)
{
    PyObject *v = PyObject_GetAttr(obj, name);
    if (v == NULL) { *ok = 0; return 0.0; }
    double d = PyFloat_AsDouble(v);
    Py_DECREF(v);
    if (d == -1.0 && PyErr_Occurred()) { *ok = 0; }
    return d;
}

static long long get_ll(PyObject *obj, PyObject *name, int *ok)
{
    PyObject *v = PyObject_GetAttr(obj, name);
    if (v == NULL) { *ok = 0; return 0; }
    long long x = PyLong_AsLongLong(v);
    Py_DECREF(v);
    if (x == -1 && PyErr_Occurred()) { *ok = 0; }
    return x;
}

/* 1 true, 0 false, -1 error */
static int get_truth(PyObject *obj, PyObject *name)
{
    PyObject *v = PyObject_GetAttr(obj, name);
    if (v == NULL) { return -1; }
    int t = PyObject_IsTrue(v);
    Py_DECREF(v);
    return t;
}

static int refresh_constants(FastTick *self, PyObject *servo)
{
    PyObject *config = PyObject_GetAttr(servo, s_config);
    if (config == NULL) { return -1; }
    if (self->servo_key != NULL && PyTuple_GET_ITEM(self->servo_key, 0) == servo
            && PyTuple_GET_ITEM(self->servo_key, 1) == config) {
        Py_DECREF(config);
        return 0;
    }
    PyObject *values = PyObject_CallOneArg(self->constants_fn, servo);
    if (values == NULL) { Py_DECREF(config); return -1; }
    if (!PyTuple_Check(values) || PyTuple_GET_SIZE(values) != K_COUNT) {
        PyErr_SetString(PyExc_ValueError, "constants(servo) must return the tuple of K_COUNT");
        Py_DECREF(values); Py_DECREF(config);
        return -1;
    }
    for (int i = 0; i < K_COUNT; ++i) {
        double d = PyFloat_AsDouble(PyTuple_GET_ITEM(values, i));
        if (d == -1.0 && PyErr_Occurred()) { Py_DECREF(values); Py_DECREF(config); return -1; }
        self->k[i] = d;
    }
    Py_DECREF(values);
    PyObject *key = PyTuple_Pack(2, servo, config);
    Py_DECREF(config);
    if (key == NULL) { return -1; }
    Py_XSETREF(self->servo_key, key);
    return 0;
}

/* The reader's known layout, or 0 if raw is not of it. at[3]: offsets (-1: none). */
static int layout_matches(PyObject *reader, const unsigned char *buf, Py_ssize_t len,
                          Py_ssize_t at[3], int *little)
{
    int ok = 1;
    long long length = get_ll(reader, s_length, &ok);
    if (!ok) { PyErr_Clear(); return 0; }
    if (length != len || len < 12) { return 0; }
    PyObject *segments = PyObject_GetAttr(reader, s_segments);
    if (segments == NULL) { PyErr_Clear(); return 0; }
    int match = PyTuple_Check(segments);
    for (Py_ssize_t i = 0; match && i < PyTuple_GET_SIZE(segments); ++i) {
        PyObject *seg = PyTuple_GET_ITEM(segments, i); /* (start, end, bytes) */
        if (!PyTuple_Check(seg) || PyTuple_GET_SIZE(seg) != 3) { match = 0; break; }
        Py_ssize_t start = PyLong_AsSsize_t(PyTuple_GET_ITEM(seg, 0));
        PyObject *b = PyTuple_GET_ITEM(seg, 2);
        if (start < 0 || !PyBytes_Check(b) || start + PyBytes_GET_SIZE(b) > len) {
            PyErr_Clear(); match = 0; break;
        }
        match = memcmp(buf + start, PyBytes_AS_STRING(b), (size_t)PyBytes_GET_SIZE(b)) == 0;
    }
    Py_DECREF(segments);
    if (!match) { return 0; }
    PyObject *known = PyObject_GetAttr(reader, s_known);
    if (known == NULL) { PyErr_Clear(); return 0; }
    /* (stamp struct, f64 struct, names, counts, index, (at_p, at_v, at_e)) */
    if (!PyTuple_Check(known) || PyTuple_GET_SIZE(known) != 6
            || !PyTuple_Check(PyTuple_GET_ITEM(known, 5))
            || PyTuple_GET_SIZE(PyTuple_GET_ITEM(known, 5)) != 3) {
        Py_DECREF(known);
        return 0;
    }
    PyObject *offsets = PyTuple_GET_ITEM(known, 5);
    for (int i = 0; i < 3; ++i) {
        PyObject *o = PyTuple_GET_ITEM(offsets, i);
        at[i] = o == Py_None ? -1 : PyLong_AsSsize_t(o);
        if (at[i] == -1 && PyErr_Occurred()) { PyErr_Clear(); Py_DECREF(known); return 0; }
        if (at[i] + 8 > len) { Py_DECREF(known); return 0; }
    }
    Py_DECREF(known);
    *little = buf[1] == 1;
    return 1;
}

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

static int set_attr_steal(PyObject *obj, PyObject *name, PyObject *value)
{
    if (value == NULL) { return -1; }
    int r = PyObject_SetAttr(obj, name, value);
    Py_DECREF(value);
    return r;
}

/* The rcl publisher of node.<attr> (rclpy's Publisher), or NULL with an exception. */
static const rcl_publisher_t *publisher_of(FastTick *self, PyObject *node, PyObject *attr,
                                           const char *what)
{
    PyObject *pub = PyObject_GetAttr(node, attr);
    PyObject *inner = pub ? PyObject_GetAttr(pub, s_handle_attr) : NULL;
    PyObject *ptr = inner ? PyObject_GetAttr(inner, s_pointer) : NULL; /* raises if destroyed */
    Py_XDECREF(pub);
    Py_XDECREF(inner);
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

/* Publish the servo state of a TRACK tick: the template with the nine values of
 * ServoState.as_tuple() (stamp in seconds, q, v, effort, error, current, voltage,
 * saturated, mode) in the order and arithmetic of the Python tick. 0, or -1 raised. */
static int publish_state(FastTick *self, PyObject *node, long long t, double q, double v,
                         const Tick *out)
{
    const rcl_publisher_t *publisher = publisher_of(self, node, s_pub_state, "servo state");
    if (publisher == NULL) { return -1; }
    const double values[9] = {(double)t * 1e-9, q, v, out->effort, out->error, out->current,
                              out->voltage, (double)out->saturated, (double)MODE_TRACK};
    unsigned char *buf = self->state_buf; /* the GIL is held: one tick at a time */
    memcpy(buf, self->state_template, (size_t)self->state_len);
    memcpy(buf + self->state_data_at, values, sizeof values); /* little-endian, as CDR here */
    rcl_serialized_message_t msg = rmw_get_zero_initialized_serialized_message();
    msg.buffer = buf;
    msg.buffer_length = msg.buffer_capacity = (size_t)self->state_len;
    msg.allocator = rcutils_get_default_allocator();
    rcl_ret_t ret = rcl_publish_serialized_message(publisher, &msg, NULL);
    if (ret != RCL_RET_OK) {
        PyErr_Format(self->error_type, "failed to publish the servo state: %s",
                     rcl_get_error_string().str);
        rcl_reset_error();
        return -1;
    }
    self->states++;
    return 0;
}

static PyObject *FastTick_call(FastTick *self, PyObject *args, PyObject *kwargs)
{
    PyObject *raw;
    if (!PyArg_ParseTuple(args, "O", &raw)) { return NULL; }
    if (!PyBytes_Check(raw)) { return hand_over(self, raw); }
    const unsigned char *buf = (const unsigned char *)PyBytes_AS_STRING(raw);
    Py_ssize_t len = PyBytes_GET_SIZE(raw);
    PyObject *node = self->node;
    int ok = 1;

    /* --- _on_joint_states_raw: this joint's entry at the reader's known offsets --- */
    PyObject *reader = PyObject_GetAttr(node, s_reader);
    if (reader == NULL) { return NULL; }
    Py_ssize_t at[3];
    int little = 1;
    int same = layout_matches(reader, buf, len, at, &little);
    Py_DECREF(reader);
    if (!same || at[0] < 0 || at[1] < 0) { return hand_over(self, raw); }
    int32_t sec = (int32_t)read_u32(buf + 4, little);
    uint32_t nanosec = read_u32(buf + 8, little);
    long long t = (long long)sec * 1000000000LL + (long long)nanosec;
    double q = read_f64(buf + at[0], little);
    double v = read_f64(buf + at[1], little);
    double e = at[2] < 0 ? 0.0 : read_f64(buf + at[2], little);
    long long last = get_ll(node, s_last_stamp, &ok);
    if (!ok) { return NULL; }
    if (t <= last || t < 0) { return hand_over(self, raw); } /* older, or a re-sent step */
    int flag;
    if ((flag = get_truth(node, s_sensor_lost)) != 0) {
        return flag < 0 ? NULL : hand_over(self, raw);
    }
    if ((flag = get_truth(node, s_master_lost)) != 0) {
        return flag < 0 ? NULL : hand_over(self, raw);
    }
    int state_readers = get_truth(node, s_state_readers);
    if (state_readers < 0) { return NULL; }
    if (state_readers && self->state_template == NULL) { /* Python publishes the state */
        return hand_over(self, raw);
    }
    if ((flag = get_truth(node, s_woken)) != 0) { /* lockstep waiting, or its first tick */
        return flag < 0 ? NULL : hand_over(self, raw);
    }
    int lockstep = get_truth(node, s_lockstep);
    if (lockstep < 0) { return NULL; }

    /* --- _try_tick: the set-point of this step (SetpointBuffer.at) --- */
    PyObject *servo = PyObject_GetAttr(node, s_servo);
    if (servo == NULL) { return NULL; }
    if (refresh_constants(self, servo) < 0) { Py_DECREF(servo); return NULL; }
    int energised = get_truth(servo, s_energised);
    int latched = get_truth(servo, s_latched);
    if (energised < 0 || latched < 0) { Py_DECREF(servo); return NULL; }
    const double *k = self->k;
    if (!energised || latched || !(fabs(q) <= k[K_SANE_Q] && fabs(v) <= k[K_SANE_V])
            || fabs(v) > k[K_V_MAX]) {
        Py_DECREF(servo);
        return hand_over(self, raw); /* OFF, LATCHED, a sensor fault, the over-speed brake */
    }
    PyObject *buffer = PyObject_GetAttr(node, s_setpoints);
    if (buffer == NULL) { Py_DECREF(servo); return NULL; }
    PyObject *items = PyObject_GetAttr(buffer, s_items);
    Py_DECREF(buffer);
    if (items == NULL || !PyList_Check(items)) {
        Py_XDECREF(items); Py_DECREF(servo);
        return PyErr_Occurred() ? NULL : hand_over(self, raw);
    }
    PyObject *sp = NULL;
    long long sp_stamp = 0;
    for (Py_ssize_t i = PyList_GET_SIZE(items) - 1; i >= 0; --i) {
        PyObject *cand = PyList_GET_ITEM(items, i);
        long long s = get_ll(cand, s_stamp_ns, &ok);
        if (!ok) { Py_DECREF(items); Py_DECREF(servo); return NULL; }
        if (s <= t) { sp = cand; sp_stamp = s; break; }
    }
    if (sp == NULL) { Py_DECREF(items); Py_DECREF(servo); return hand_over(self, raw); }
    Py_INCREF(sp);
    Py_DECREF(items);
    long long valid_for = get_ll(sp, s_valid_for, &ok);
    double p0 = get_double(sp, s_position, &ok);
    double v0 = get_double(sp, s_velocity, &ok);
    double a0 = get_double(sp, s_acceleration, &ok);
    double ff0 = get_double(sp, s_feedforward, &ok);
    Py_DECREF(sp);
    if (!ok) { Py_DECREF(servo); return NULL; }
    long long expires = sp_stamp + valid_for;
    if (lockstep && t >= expires) { Py_DECREF(servo); return hand_over(self, raw); }
    /* _mode_for: TRACK only */
    double age_s = (double)(t - expires) * 1e-9;
    if (age_s > k[K_BRAKE_TIMEOUT] || age_s > k[K_HOLD_TIMEOUT]) {
        Py_DECREF(servo);
        return hand_over(self, raw);
    }
    /* Setpoint.desired_at */
    double tau = (double)(t - sp_stamp) * 1e-9;
    double q_d = p0 + v0 * tau + 0.5 * a0 * tau * tau;
    double v_d = v0 + a0 * tau;
    double ff = k[K_USE_FF] != 0.0 ? ff0 : 0.0;
    Tick out;
    if (!track(k, q, v, q_d, v_d, a0, ff, &out)) {
        Py_DECREF(servo);
        return hand_over(self, raw); /* Python holds or raises, as it would */
    }

    /* --- the effort command: the writer's bytes, stamp and value patched, published --- */
    PyObject *command = PyBytes_FromStringAndSize((const char *)self->effort_template,
                                                  self->effort_len);
    if (command == NULL) { Py_DECREF(servo); return NULL; }
    unsigned char *c = (unsigned char *)PyBytes_AS_STRING(command);
    int32_t c_sec = (int32_t)(t / 1000000000LL);
    uint32_t c_ns = (uint32_t)(t % 1000000000LL);
    memcpy(c + self->effort_stamp_at, &c_sec, 4);
    memcpy(c + self->effort_stamp_at + 4, &c_ns, 4);
    memcpy(c + self->effort_value_at, &out.effort, 8);
    const rcl_publisher_t *publisher = publisher_of(self, node, s_pub_effort, "effort");
    if (publisher == NULL) { Py_DECREF(command); Py_DECREF(servo); return NULL; }
    rcl_serialized_message_t msg = rmw_get_zero_initialized_serialized_message();
    msg.buffer = c;
    msg.buffer_length = (size_t)self->effort_len;
    msg.buffer_capacity = (size_t)self->effort_len;
    msg.allocator = rcutils_get_default_allocator();
    if (rcl_publish_serialized_message(publisher, &msg, NULL) != RCL_RET_OK) {
        PyErr_Format(self->error_type, "failed to publish the effort command: %s",
                     rcl_get_error_string().str);
        rcl_reset_error();
        Py_DECREF(command); Py_DECREF(servo);
        return NULL;
    }

    /* --- the servo state, where anyone listens: ServoState.as_tuple() of a TRACK tick --- */
    if (state_readers && publish_state(self, node, t, q, v, &out) < 0) {
        Py_DECREF(command); Py_DECREF(servo);
        return NULL;
    }

    /* --- what the Python tick leaves behind --- */
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    int r = 0;
    r |= set_attr_steal(node, s_last_wall,
                        PyFloat_FromDouble((double)now.tv_sec + now.tv_nsec * 1e-9));
    /* _reading and _last_output: kept here, built by reading() / output() when the node
     * asks (SlaveNode._take_c_tick) */
    self->has_last = 1;
    self->last_t = t;
    self->last_q = q;
    self->last_v = v;
    self->last_e = e;
    self->last = out;
    r |= PyObject_SetAttr(node, s_tick_in_c, Py_True);
    r |= PyObject_SetAttr(node, s_waiting, Py_None);
    r |= PyObject_SetAttr(servo, s_hold, Py_None);
    r |= set_attr_steal(node, s_last_stamp, PyLong_FromLongLong(t));
    r |= PyObject_SetAttr(node, s_last_command, command);
    Py_DECREF(command);
    Py_DECREF(servo);
    long long ticks = get_ll(node, s_ticks, &ok);
    long long sat = get_ll(node, s_saturated_ticks, &ok);
    if (r || !ok) { return NULL; }
    if (set_attr_steal(node, s_ticks, PyLong_FromLongLong(ticks + 1)) < 0
            || set_attr_steal(node, s_saturated_ticks,
                              PyLong_FromLongLong(sat + out.saturated)) < 0) {
        return NULL;
    }
    self->ticks++;
    Py_RETURN_NONE;
}

static int FastTick_init(FastTick *self, PyObject *args, PyObject *kwargs)
{
    PyObject *node, *fallback, *constants_fn, *make_reading, *make_output, *error_type;
    Py_buffer tmpl;
    Py_ssize_t stamp_at, value_at;
    if (!PyArg_ParseTuple(args, "OOOOOOy*nn", &node, &fallback, &constants_fn,
                          &make_reading, &make_output, &error_type, &tmpl, &stamp_at,
                          &value_at)) {
        return -1;
    }
    if (stamp_at < 0 || stamp_at + 8 > tmpl.len || value_at < 0 || value_at + 8 > tmpl.len) {
        PyBuffer_Release(&tmpl);
        PyErr_SetString(PyExc_ValueError, "offsets outside the effort template");
        return -1;
    }
    PyMem_Free(self->effort_template); /* __init__ called again */
    self->effort_template = PyMem_Malloc((size_t)tmpl.len);
    if (self->effort_template == NULL) { PyBuffer_Release(&tmpl); PyErr_NoMemory(); return -1; }
    memcpy(self->effort_template, tmpl.buf, (size_t)tmpl.len);
    self->effort_len = tmpl.len;
    self->effort_stamp_at = stamp_at;
    self->effort_value_at = value_at;
    PyBuffer_Release(&tmpl);
#define KEEP(field, value) Py_INCREF(value); Py_XSETREF(self->field, value)
    KEEP(node, node); KEEP(fallback, fallback); KEEP(constants_fn, constants_fn);
    KEEP(make_reading, make_reading); KEEP(make_output, make_output);
    KEEP(error_type, error_type);
#undef KEEP
    return 0;
}

static void FastTick_dealloc(FastTick *self)
{
    PyObject_GC_UnTrack(self);
    Py_CLEAR(self->node); Py_CLEAR(self->fallback); Py_CLEAR(self->constants_fn);
    Py_CLEAR(self->make_reading); Py_CLEAR(self->make_output); Py_CLEAR(self->error_type);
    Py_CLEAR(self->servo_key);
    PyMem_Free(self->effort_template);
    PyMem_Free(self->state_template);
    PyMem_Free(self->state_buf);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int FastTick_traverse(FastTick *self, visitproc visit, void *arg)
{
    Py_VISIT(self->node); Py_VISIT(self->fallback); Py_VISIT(self->constants_fn);
    Py_VISIT(self->make_reading); Py_VISIT(self->make_output); Py_VISIT(self->error_type);
    Py_VISIT(self->servo_key);
    return 0;
}

static int FastTick_clear(FastTick *self)
{
    Py_CLEAR(self->node); Py_CLEAR(self->fallback); Py_CLEAR(self->constants_fn);
    Py_CLEAR(self->make_reading); Py_CLEAR(self->make_output); Py_CLEAR(self->error_type);
    Py_CLEAR(self->servo_key);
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
    if (!self->has_last) { Py_RETURN_NONE; }
    return PyObject_CallFunction(self->make_reading, "Lddd", self->last_t, self->last_q,
                                 self->last_v, self->last_e);
}

static PyObject *FastTick_output(FastTick *self, PyObject *unused)
{
    if (!self->has_last) { Py_RETURN_NONE; }
    return PyObject_CallFunction(self->make_output, "Lddddddi", self->last_t, self->last_q,
                                 self->last_v, self->last.effort, self->last.error,
                                 self->last.current, self->last.voltage, self->last.saturated);
}

static PyObject *FastTick_set_state_template(FastTick *self, PyObject *args)
{
    Py_buffer tmpl;
    Py_ssize_t data_at;
    if (PyTuple_GET_SIZE(args) == 1 && PyTuple_GET_ITEM(args, 0) == Py_None) {
        PyMem_Free(self->state_template); /* None: Python publishes the state again */
        PyMem_Free(self->state_buf);
        self->state_template = self->state_buf = NULL;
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
    PyMem_Free(self->state_template);
    PyMem_Free(self->state_buf);
    self->state_template = copy;
    self->state_buf = buf;
    self->state_len = tmpl.len;
    self->state_data_at = data_at;
    PyBuffer_Release(&tmpl);
    Py_RETURN_NONE;
}

static PyObject *FastTick_get_states(FastTick *self, void *closure)
{
    return PyLong_FromLongLong(self->states);
}

static PyMethodDef FastTick_methods[] = {
    {"set_state_template", (PyCFunction)FastTick_set_state_template, METH_VARARGS,
     "set_state_template(template, data_at): publish the servo state here too (the "
     "Float64MultiArrayWriter's bytes, its nine values at data_at); "
     "set_state_template(None): hand such ticks to Python again."},
    {"reading", (PyCFunction)FastTick_reading, METH_NOARGS,
     "The JointReading of the last tick taken here (None before one)."},
    {"output", (PyCFunction)FastTick_output, METH_NOARGS,
     "The ServoOutput of the last tick taken here (None before one)."},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef FastTick_getset[] = {
    {"ticks", (getter)FastTick_get_ticks, NULL, "ticks computed here", NULL},
    {"fallbacks", (getter)FastTick_get_fallbacks, NULL, "messages handed to Python", NULL},
    {"states", (getter)FastTick_get_states, NULL, "servo states published here", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject FastTickType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "joint_slave._fasttick.FastTick",
    .tp_basicsize = sizeof(FastTick),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_BASETYPE,
    .tp_doc = "FastTick(node, fallback, constants, JointReading, make_output, RCLError, "
              "effort_template, stamp_at, value_at): a slave's /joint_states callback "
              "(fast_tick.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)FastTick_init,
    .tp_dealloc = (destructor)FastTick_dealloc,
    .tp_traverse = (traverseproc)FastTick_traverse,
    .tp_clear = (inquiry)FastTick_clear,
    .tp_call = (ternaryfunc)FastTick_call,
    .tp_getset = FastTick_getset,
    .tp_methods = FastTick_methods,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_fasttick", "A slave's nominal servo tick in C (fast_tick.py).",
    -1, NULL,
};

PyMODINIT_FUNC PyInit__fasttick(void)
{
    if (intern_all() < 0 || PyType_Ready(&FastTickType) < 0) { return NULL; }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) { return NULL; }
    Py_INCREF(&FastTickType);
    if (PyModule_AddObject(m, "FastTick", (PyObject *)&FastTickType) < 0) {
        Py_DECREF(&FastTickType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
