/*
 * A slave's loop state and set-point buffer as typed objects (_loopstate.c): the compiled
 * twins of loop_state.LoopState and setpoints.SetpointBuffer. The node, its servo and the
 * compiled tick (_fasttick.c) share one object of each; C reads their fields here, never
 * a Python attribute.
 */
#ifndef JOINT_SLAVE_LOOPSTATE_H
#define JOINT_SLAVE_LOOPSTATE_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

/* At most this many set-points are kept (SetpointBuffer's keep is below it). */
#define MAX_SETPOINTS 16

typedef struct {
    long long stamp, valid_for;
    double position, velocity, acceleration, feedforward;
} Sp;

typedef struct {
    PyObject_HEAD
    int keep, n;
    Sp sp[MAX_SETPOINTS];         /* oldest first, as SetpointBuffer.items */
    PyObject *obj[MAX_SETPOINTS]; /* their Setpoint objects; NULL: filed from bytes, made
                                     when Python asks for it */
    PyObject *make;               /* Setpoint(stamp, q, v, a, ff, valid_for) */
    PyObject *fields;             /* Setpoint -> (stamp, q, v, a, ff, valid_for) */
} SetpointBufferObject;

typedef struct {
    PyObject_HEAD
    /* servo.ServoFlags */
    char energised, latched;
    PyObject *latch_reason, *hold_position, *brake_position;
    /* loop_state.LoopState */
    SetpointBufferObject *setpoints;
    char lockstep;
    long long last_stamp;
    PyObject *last_command;       /* bytes, or NULL / None */
    char sensor_lost, master_lost;
    int state_readers;
    char woken_by_setpoints;
    PyObject *waiting_since;      /* float, or NULL / None */
    double last_reading_wall;
    long long ticks, saturated_ticks;
    char tick_in_c;
} LoopStateObject;

extern PyTypeObject SetpointBufferType;
extern PyTypeObject LoopStateType;

/* Replace the buffer's set-points by sps[0..n) (oldest first), keeping the Setpoint object
 * of every stamp it held: the receive thread's filing, written back. */
void setpoint_buffer_replace(SetpointBufferObject *buf, const Sp *sps, int n);

#endif
