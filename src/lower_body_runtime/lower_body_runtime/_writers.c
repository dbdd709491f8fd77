/*
 * WriterSet: the writers (rmw publisher GIDs) a reader takes samples from, checked per
 * sample by the compiled takes without Python, with the GIL or without. The compiled twin
 * of lower_body_runtime.writers.PyWriterSet, which is the reference (test_writers.py runs
 * both through the same operations). Python fills it from the ROS graph
 * (lower_body_runtime.senders); nothing here decides who is allowed.
 *
 * A sample of any other writer is dropped and counted per writer: the first
 * WRITERSET_MAX_FOREIGN such writers are listed with their counts, and each new one
 * triggers the wake guard condition (an rcl guard condition, set by set_wake), so the
 * node's Python looks at the graph once per new writer, not per sample.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <pthread.h>
#include <string.h>

#include <rcl/error_handling.h>
#include <rcl/guard_condition.h>

#include "_writerset.h"

#define GID_SIZE 16
#define MAX_ALLOWED 8
#define MAX_FOREIGN 16

typedef struct {
    PyObject_HEAD
    pthread_mutex_t lock;
    int n_allowed;
    uint8_t allowed[MAX_ALLOWED][GID_SIZE];
    int n_foreign;
    uint8_t foreign[MAX_FOREIGN][GID_SIZE];
    unsigned long long foreign_count[MAX_FOREIGN];
    unsigned long long accepted, dropped, unlisted, wakes;
    rcl_guard_condition_t *wake;
} WriterSet;

static int admit(PyObject *obj, const uint8_t *gid)
{
    WriterSet *ws = (WriterSet *)obj;
    int ok = 0;
    rcl_guard_condition_t *wake = NULL;
    pthread_mutex_lock(&ws->lock);
    for (int i = 0; i < ws->n_allowed && !ok; ++i) {
        ok = memcmp(ws->allowed[i], gid, GID_SIZE) == 0;
    }
    if (ok) {
        ws->accepted++;
    } else {
        ws->dropped++;
        int k = 0;
        while (k < ws->n_foreign && memcmp(ws->foreign[k], gid, GID_SIZE) != 0) {
            ++k;
        }
        if (k < ws->n_foreign) {
            ws->foreign_count[k]++;
        } else if (k < MAX_FOREIGN) {
            memcpy(ws->foreign[k], gid, GID_SIZE);
            ws->foreign_count[k] = 1;
            ws->n_foreign++;
            ws->wakes++;
            wake = ws->wake;
        } else {
            ws->unlisted++;
        }
    }
    pthread_mutex_unlock(&ws->lock);
    if (wake != NULL && rcl_trigger_guard_condition(wake) != RCL_RET_OK) {
        rcl_reset_error(); /* the node's refresh timer looks at the graph anyway */
    }
    return ok;
}

static const WriterSetApi api = {NULL, admit};

static PyObject *WriterSet_new(PyTypeObject *type, PyObject *args, PyObject *kwargs)
{
    if (!PyArg_ParseTuple(args, ":WriterSet")) {
        return NULL;
    }
    WriterSet *ws = (WriterSet *)type->tp_alloc(type, 0);
    if (ws != NULL) {
        pthread_mutex_init(&ws->lock, NULL);
    }
    return (PyObject *)ws;
}

static void WriterSet_dealloc(WriterSet *ws)
{
    pthread_mutex_destroy(&ws->lock);
    Py_TYPE(ws)->tp_free((PyObject *)ws);
}

/* A GID from bytes of GID_SIZE: 0 and ValueError otherwise. */
static int read_gid(PyObject *item, uint8_t *out)
{
    if (!PyBytes_Check(item) || PyBytes_GET_SIZE(item) != GID_SIZE) {
        PyErr_SetString(PyExc_ValueError, "a GID is 16 bytes");
        return 0;
    }
    memcpy(out, PyBytes_AS_STRING(item), GID_SIZE);
    return 1;
}

static PyObject *WriterSet_set_allowed(WriterSet *ws, PyObject *arg)
{
    PyObject *seq = PySequence_Fast(arg, "set_allowed() takes a sequence of GIDs");
    if (seq == NULL) {
        return NULL;
    }
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    uint8_t gids[MAX_ALLOWED][GID_SIZE];
    int count = 0;
    for (Py_ssize_t i = 0; i < n; ++i) {
        uint8_t gid[GID_SIZE];
        if (!read_gid(PySequence_Fast_GET_ITEM(seq, i), gid)) {
            Py_DECREF(seq);
            return NULL;
        }
        int seen = 0;
        for (int j = 0; j < count && !seen; ++j) {
            seen = memcmp(gids[j], gid, GID_SIZE) == 0;
        }
        if (seen) {
            continue;
        }
        if (count == MAX_ALLOWED) {
            Py_DECREF(seq);
            PyErr_SetString(PyExc_ValueError, "at most 8 allowed writers");
            return NULL;
        }
        memcpy(gids[count++], gid, GID_SIZE);
    }
    Py_DECREF(seq);
    pthread_mutex_lock(&ws->lock);
    memcpy(ws->allowed, gids, sizeof gids);
    ws->n_allowed = count;
    /* a listed writer now allowed is no longer foreign: its list entry goes */
    int kept = 0;
    for (int k = 0; k < ws->n_foreign; ++k) {
        int now_allowed = 0;
        for (int j = 0; j < count && !now_allowed; ++j) {
            now_allowed = memcmp(gids[j], ws->foreign[k], GID_SIZE) == 0;
        }
        if (!now_allowed) {
            memmove(ws->foreign[kept], ws->foreign[k], GID_SIZE);
            ws->foreign_count[kept++] = ws->foreign_count[k];
        }
    }
    ws->n_foreign = kept;
    pthread_mutex_unlock(&ws->lock);
    Py_RETURN_NONE;
}

static PyObject *WriterSet_admit(WriterSet *ws, PyObject *arg)
{
    uint8_t gid[GID_SIZE];
    if (!read_gid(arg, gid)) {
        return NULL;
    }
    return PyBool_FromLong(admit((PyObject *)ws, gid));
}

static PyObject *WriterSet_allowed(WriterSet *ws, PyObject *unused)
{
    uint8_t gids[MAX_ALLOWED][GID_SIZE];
    pthread_mutex_lock(&ws->lock);
    int n = ws->n_allowed;
    memcpy(gids, ws->allowed, sizeof gids);
    pthread_mutex_unlock(&ws->lock);
    PyObject *out = PyTuple_New(n);
    for (int i = 0; out != NULL && i < n; ++i) {
        PyObject *b = PyBytes_FromStringAndSize((const char *)gids[i], GID_SIZE);
        if (b == NULL) {
            Py_CLEAR(out);
            break;
        }
        PyTuple_SET_ITEM(out, i, b);
    }
    return out;
}

static PyObject *WriterSet_foreign(WriterSet *ws, PyObject *unused)
{
    uint8_t gids[MAX_FOREIGN][GID_SIZE];
    unsigned long long counts[MAX_FOREIGN];
    pthread_mutex_lock(&ws->lock);
    int n = ws->n_foreign;
    memcpy(gids, ws->foreign, sizeof gids);
    memcpy(counts, ws->foreign_count, sizeof counts);
    pthread_mutex_unlock(&ws->lock);
    PyObject *out = PyTuple_New(n);
    for (int i = 0; out != NULL && i < n; ++i) {
        PyObject *pair = Py_BuildValue("(y#K)", (const char *)gids[i], (Py_ssize_t)GID_SIZE,
                                       counts[i]);
        if (pair == NULL) {
            Py_CLEAR(out);
            break;
        }
        PyTuple_SET_ITEM(out, i, pair);
    }
    return out;
}

static PyObject *WriterSet_set_wake(WriterSet *ws, PyObject *arg)
{
    void *p = arg == Py_None ? NULL : PyLong_AsVoidPtr(arg);
    if (PyErr_Occurred()) {
        return NULL;
    }
    pthread_mutex_lock(&ws->lock);
    ws->wake = p;
    pthread_mutex_unlock(&ws->lock);
    Py_RETURN_NONE;
}

static PyObject *WriterSet_get_counts(WriterSet *ws, void *closure)
{
    pthread_mutex_lock(&ws->lock);
    unsigned long long c[4] = {ws->accepted, ws->dropped, ws->unlisted, ws->wakes};
    pthread_mutex_unlock(&ws->lock);
    return Py_BuildValue("(KKKK)", c[0], c[1], c[2], c[3]);
}

static PyMethodDef WriterSet_methods[] = {
    {"set_allowed", (PyCFunction)WriterSet_set_allowed, METH_O,
     "set_allowed(gids): the writers whose samples are taken (at most 8; duplicates once); "
     "listed foreign writers among them are unlisted."},
    {"admit", (PyCFunction)WriterSet_admit, METH_O,
     "admit(gid) -> bool: the check the compiled takes make, counted the same way."},
    {"allowed", (PyCFunction)WriterSet_allowed, METH_NOARGS, "allowed() -> tuple of GIDs"},
    {"foreign", (PyCFunction)WriterSet_foreign, METH_NOARGS,
     "foreign() -> tuple of (gid, samples dropped), in the order first seen"},
    {"set_wake", (PyCFunction)WriterSet_set_wake, METH_O,
     "set_wake(guard_pointer | None): the rcl guard condition triggered at a new foreign "
     "writer"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef WriterSet_getset[] = {
    {"counts", (getter)WriterSet_get_counts, NULL,
     "(accepted, dropped, dropped of unlisted writers, wakes)", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject WriterSetType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_runtime._writers.WriterSet",
    .tp_basicsize = sizeof(WriterSet),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "WriterSet(): no writer allowed yet (see the file's comment).",
    .tp_new = WriterSet_new,
    .tp_dealloc = (destructor)WriterSet_dealloc,
    .tp_methods = WriterSet_methods,
    .tp_getset = WriterSet_getset,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_writers",
    "The writers a reader takes samples from, for the compiled takes (see the file).", -1,
    NULL,
};

PyMODINIT_FUNC PyInit__writers(void)
{
    if (PyType_Ready(&WriterSetType) < 0) {
        return NULL;
    }
    static WriterSetApi bound;
    bound = api;
    bound.type = &WriterSetType;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) {
        return NULL;
    }
    PyObject *capsule = PyCapsule_New(&bound, WRITERSET_CAPSULE, NULL);
    if (PyModule_AddObjectRef(m, "WriterSet", (PyObject *)&WriterSetType) < 0
            || capsule == NULL || PyModule_AddObject(m, "API", capsule) < 0) {
        Py_XDECREF(capsule);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
