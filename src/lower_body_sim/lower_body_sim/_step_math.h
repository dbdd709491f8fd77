/*
 * What the sim's C parts share (_shaping.c, _nominalstep.c): a held buffer, and the
 * peak-torque limit of one command, written once so that both compute it alike (bit for bit
 * numpy's min(max(tau, lo), hi) for a finite tau; see PybulletLowerBody._limit).
 */
#ifndef LOWER_BODY_SIM_STEP_MATH_H
#define LOWER_BODY_SIM_STEP_MATH_H

#include <Python.h>

typedef struct {
    Py_buffer view;
    int held;
} Buf;

static inline void release(Buf *b)
{
    if (b->held) {
        PyBuffer_Release(&b->view);
        b->held = 0;
    }
}

static inline double limit_one(double tau, double lo, double hi)
{
    double l = tau < lo ? lo : tau;
    return l > hi ? hi : l;
}

#endif
