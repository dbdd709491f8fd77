/*
 * The C interface of lower_body_runtime._writers.WriterSet (_writers.c), handed to the
 * compiled takes (_rclhot.c, _rxcalls.c, joint_slave/_fasttick.c) as a capsule by
 * bind_writers(): the type, to check what they are handed, and the check itself.
 */
#ifndef LOWER_BODY_WRITERSET_H
#define LOWER_BODY_WRITERSET_H

#include <Python.h>
#include <stdint.h>

#define WRITERSET_CAPSULE "lower_body_runtime._writers.API"

typedef struct {
    PyTypeObject *type;
    /* 1: the sample's writer (gid: rmw's 16 bytes) is allowed; 0: drop the sample (counted).
     * Any thread, with or without the GIL. */
    int (*admit)(PyObject *writers, const uint8_t *gid);
} WriterSetApi;

/* The API in capsule (None: unbind); 0 and an exception set if it is not one. */
static inline int writerset_bind(const WriterSetApi **api, PyObject *capsule)
{
    if (capsule == Py_None) {
        *api = NULL;
        return 1;
    }
    const WriterSetApi *p = PyCapsule_GetPointer(capsule, WRITERSET_CAPSULE);
    if (p == NULL) {
        return 0;
    }
    *api = p;
    return 1;
}

/* writers as handed in: NULL for None; 0 and TypeError for anything but a bound WriterSet. */
static inline int writerset_arg(const WriterSetApi *api, PyObject *arg, PyObject **writers)
{
    if (arg == Py_None) {
        *writers = NULL;
        return 1;
    }
    if (api == NULL || !PyObject_TypeCheck(arg, api->type)) {
        PyErr_SetString(PyExc_TypeError, "a compiled WriterSet or None is required");
        return 0;
    }
    *writers = arg;
    return 1;
}

#endif
