/*
 * The hot wait of LeanExecutor (runtime.py) over rcl's C API, and the take and publish of
 * serialized messages it serves.
 *
 * Why this exists: with seven processes taking turns on two cores, every wake-up
 * of a node starts on cold caches, and the Python around rcl's calls (filling the wait set
 * entity by entity through rclpy's binding, one Python list of pointers per entity kind,
 * a dict of message-info timestamps built and thrown away per take) costs several times its
 * warm figure. Here one call fills rclpy's own wait set, waits with the GIL released and
 * returns the indices of what is ready; one call takes a serialized message as bytes; one
 * call polls the cold tier (services, clients, QoS events); one call repeats the hot wait
 * and serves the readers of bytes until Python has something to do (serve()).
 *
 * Written by hand because rclpy has no such path; kept to these calls. Everything is
 * rcl's public API (rcl/wait.h, rcl/subscription.h, rcl/publisher.h); the handles are
 * rclpy's (their ``pointer``), owned and kept alive by the executor, which collects its
 * lists again whenever a node creates or destroys an entity. Nothing here decides anything.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>

#include <rcl/error_handling.h>
#include <rcl/publisher.h>
#include <rcl/subscription.h>
#include <rcl/wait.h>
#include <rcutils/allocator.h>
#include <rmw/serialized_message.h>
#include <time.h>

#include "_writerset.h"

static const WriterSetApi *writers_api = NULL; /* bind_writers() */

static PyObject *rcl_error_type = NULL; /* rclpy's RCLError, set by set_error_type() */

static PyObject *raise_rcl(const char *what)
{
    PyErr_Format(rcl_error_type ? rcl_error_type : PyExc_RuntimeError, "%s: %s", what,
                 rcl_get_error_string().str);
    rcl_reset_error();
    return NULL;
}

static void *as_pointer(PyObject *item)
{
    void *p = PyLong_AsVoidPtr(item);
    if (p == NULL && !PyErr_Occurred()) {
        PyErr_SetString(PyExc_ValueError, "null handle pointer");
    }
    return p;
}

/* ready(array, size) -> tuple of the indices whose entry rcl left non-null */
static PyObject *ready_indices(const void *const *entries, size_t size)
{
    size_t n = 0;
    for (size_t i = 0; i < size; ++i) {
        n += entries[i] != NULL;
    }
    PyObject *out = PyTuple_New((Py_ssize_t)n);
    if (out == NULL) {
        return NULL;
    }
    Py_ssize_t k = 0;
    for (size_t i = 0; i < size && k < (Py_ssize_t)n; ++i) {
        if (entries[i] != NULL) {
            PyTuple_SET_ITEM(out, k++, PyLong_FromSize_t(i));
        }
    }
    return out;
}

PyDoc_STRVAR(wait_doc,
"wait(wait_set_ptr, subscriptions, timers, guards, timeout_ns) -> (subs, timers, guards)\n\n"
"Clear the rcl wait set, add the subscriptions, timers and guard conditions (tuples of\n"
"rcl pointers, rclpy's handle.pointer), wait up to timeout_ns (negative: forever) with\n"
"the GIL released, and return the indices of the ready ones in each tuple (all empty on\n"
"a timeout).");

/* Fill the wait set and wait: 1 ready or timed out (*timed_out), 0 error (raised). */
static int fill_and_wait(rcl_wait_set_t *ws, PyObject *subs, PyObject *timers, PyObject *guards,
                         long long timeout_ns, int *timed_out)
{
    *timed_out = 0;
    if (ws == NULL || !rcl_wait_set_is_valid(ws)) {
        PyErr_SetString(rcl_error_type ? rcl_error_type : PyExc_RuntimeError,
                        "wait set is not valid");
        return 0;
    }
    if (rcl_wait_set_clear(ws) != RCL_RET_OK) {
        raise_rcl("rcl_wait_set_clear");
        return 0;
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(subs); ++i) {
        const rcl_subscription_t *s = as_pointer(PyTuple_GET_ITEM(subs, i));
        if (s == NULL) {
            return 0;
        }
        if (rcl_wait_set_add_subscription(ws, s, NULL) != RCL_RET_OK) {
            raise_rcl("rcl_wait_set_add_subscription");
            return 0;
        }
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(timers); ++i) {
        const rcl_timer_t *t = as_pointer(PyTuple_GET_ITEM(timers, i));
        if (t == NULL) {
            return 0;
        }
        if (rcl_wait_set_add_timer(ws, t, NULL) != RCL_RET_OK) {
            raise_rcl("rcl_wait_set_add_timer");
            return 0;
        }
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(guards); ++i) {
        const rcl_guard_condition_t *g = as_pointer(PyTuple_GET_ITEM(guards, i));
        if (g == NULL) {
            return 0;
        }
        if (rcl_wait_set_add_guard_condition(ws, g, NULL) != RCL_RET_OK) {
            raise_rcl("rcl_wait_set_add_guard_condition");
            return 0;
        }
    }
    rcl_ret_t ret;
    Py_BEGIN_ALLOW_THREADS
    ret = rcl_wait(ws, timeout_ns);
    Py_END_ALLOW_THREADS
    if (ret == RCL_RET_TIMEOUT) {
        rcl_reset_error();
        *timed_out = 1;
        return 1;
    }
    if (ret != RCL_RET_OK) {
        raise_rcl("rcl_wait");
        return 0;
    }
    return 1;
}

static PyObject *ready_triple(rcl_wait_set_t *ws, PyObject *subs, PyObject *timers,
                              PyObject *guards)
{
    PyObject *s = ready_indices((const void *const *)ws->subscriptions,
                                (size_t)PyTuple_GET_SIZE(subs));
    PyObject *t = ready_indices((const void *const *)ws->timers,
                                (size_t)PyTuple_GET_SIZE(timers));
    PyObject *g = ready_indices((const void *const *)ws->guard_conditions,
                                (size_t)PyTuple_GET_SIZE(guards));
    if (s == NULL || t == NULL || g == NULL) {
        Py_XDECREF(s);
        Py_XDECREF(t);
        Py_XDECREF(g);
        return NULL;
    }
    return Py_BuildValue("(NNN)", s, t, g);
}

static PyObject *hot_wait(PyObject *self, PyObject *args)
{
    unsigned long long ws_ptr;
    PyObject *subs, *timers, *guards;
    long long timeout_ns;
    if (!PyArg_ParseTuple(args, "KO!O!O!L", &ws_ptr, &PyTuple_Type, &subs, &PyTuple_Type,
                          &timers, &PyTuple_Type, &guards, &timeout_ns)) {
        return NULL;
    }
    rcl_wait_set_t *ws = (rcl_wait_set_t *)(uintptr_t)ws_ptr;
    int timed_out;
    if (!fill_and_wait(ws, subs, timers, guards, timeout_ns, &timed_out)) {
        return NULL;
    }
    if (timed_out) {
        return Py_BuildValue("(()()())");
    }
    return ready_triple(ws, subs, timers, guards);
}

PyDoc_STRVAR(poll_doc,
"poll(wait_set_ptr, services, clients, events) -> (services, clients, events)\n\n"
"The same for the cold tier: services, clients and QoS events (rcl pointers), a wait\n"
"that does not block, the indices of the ready ones.");

static PyObject *cold_poll(PyObject *self, PyObject *args)
{
    unsigned long long ws_ptr;
    PyObject *services, *clients, *events;
    if (!PyArg_ParseTuple(args, "KO!O!O!", &ws_ptr, &PyTuple_Type, &services, &PyTuple_Type,
                          &clients, &PyTuple_Type, &events)) {
        return NULL;
    }
    rcl_wait_set_t *ws = (rcl_wait_set_t *)(uintptr_t)ws_ptr;
    if (ws == NULL || !rcl_wait_set_is_valid(ws)) {
        PyErr_SetString(rcl_error_type ? rcl_error_type : PyExc_RuntimeError,
                        "wait set is not valid");
        return NULL;
    }
    if (rcl_wait_set_clear(ws) != RCL_RET_OK) {
        return raise_rcl("rcl_wait_set_clear");
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(services); ++i) {
        const rcl_service_t *p = as_pointer(PyTuple_GET_ITEM(services, i));
        if (p == NULL) {
            return NULL;
        }
        if (rcl_wait_set_add_service(ws, p, NULL) != RCL_RET_OK) {
            return raise_rcl("rcl_wait_set_add_service");
        }
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(clients); ++i) {
        const rcl_client_t *p = as_pointer(PyTuple_GET_ITEM(clients, i));
        if (p == NULL) {
            return NULL;
        }
        if (rcl_wait_set_add_client(ws, p, NULL) != RCL_RET_OK) {
            return raise_rcl("rcl_wait_set_add_client");
        }
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(events); ++i) {
        const rcl_event_t *p = as_pointer(PyTuple_GET_ITEM(events, i));
        if (p == NULL) {
            return NULL;
        }
        if (rcl_wait_set_add_event(ws, p, NULL) != RCL_RET_OK) {
            return raise_rcl("rcl_wait_set_add_event");
        }
    }
    rcl_ret_t ret = rcl_wait(ws, 0);
    if (ret == RCL_RET_TIMEOUT) {
        rcl_reset_error();
        return Py_BuildValue("(()()())");
    }
    if (ret != RCL_RET_OK) {
        return raise_rcl("rcl_wait");
    }
    PyObject *s = ready_indices((const void *const *)ws->services,
                                (size_t)PyTuple_GET_SIZE(services));
    PyObject *c = ready_indices((const void *const *)ws->clients,
                                (size_t)PyTuple_GET_SIZE(clients));
    PyObject *e = ready_indices((const void *const *)ws->events,
                                (size_t)PyTuple_GET_SIZE(events));
    if (s == NULL || c == NULL || e == NULL) {
        Py_XDECREF(s);
        Py_XDECREF(c);
        Py_XDECREF(e);
        return NULL;
    }
    return Py_BuildValue("(NNN)", s, c, e);
}

/* One buffer for every take: rcl grows it to the largest message seen. The GIL is held
 * from the take to the copy into bytes, so one buffer serves every thread. */
static rcl_serialized_message_t take_buffer;
static int take_buffer_ready = 0;

PyDoc_STRVAR(take_doc,
"take(subscription_ptr[, writers]) -> bytes | None\n\n"
"Take one serialized message from the subscription (None if it has none); with writers\n"
"(a WriterSet), of the writers it admits: the others' samples are taken and dropped.");

/* One serialized message of the subscription as bytes, of a writer that writers (NULL:
 * any) admits; Py_None if it has none. */
static PyObject *take_bytes(rcl_subscription_t *sub, PyObject *writers)
{
    if (!take_buffer_ready) {
        take_buffer = rmw_get_zero_initialized_serialized_message();
        rcutils_allocator_t allocator = rcutils_get_default_allocator();
        if (rmw_serialized_message_init(&take_buffer, 256, &allocator) != RMW_RET_OK) {
            return raise_rcl("rmw_serialized_message_init");
        }
        take_buffer_ready = 1;
    }
    for (;;) {
        rmw_message_info_t info = rmw_get_zero_initialized_message_info();
        rcl_ret_t ret = rcl_take_serialized_message(sub, &take_buffer, &info, NULL);
        if (ret == RCL_RET_SUBSCRIPTION_TAKE_FAILED) {
            rcl_reset_error();
            Py_RETURN_NONE;
        }
        if (ret != RCL_RET_OK) {
            return raise_rcl("rcl_take_serialized_message");
        }
        if (writers == NULL || writers_api->admit(writers, info.publisher_gid.data)) {
            break;
        }
    }
    return PyBytes_FromStringAndSize((const char *)take_buffer.buffer,
                                     (Py_ssize_t)take_buffer.buffer_length);
}

static PyObject *take_serialized(PyObject *self, PyObject *args)
{
    PyObject *ptr, *writers_arg = Py_None, *writers;
    if (!PyArg_ParseTuple(args, "O|O", &ptr, &writers_arg)
            || !writerset_arg(writers_api, writers_arg, &writers)) {
        return NULL;
    }
    rcl_subscription_t *sub = as_pointer(ptr);
    if (sub == NULL) {
        return NULL;
    }
    return take_bytes(sub, writers);
}

/* What ends serve(), set from Python: the executor's ServeFlags (executor.py, whose
 * pure-Python ServeFlags is the same two fields). */
typedef struct {
    PyObject_HEAD
    char shutdown; /* the executor shut down */
    char stop;     /* the hot wait's entities or lazy readers changed */
} ServeFlags;

static PyMemberDef ServeFlags_members[] = {
    {"shutdown", T_BOOL, offsetof(ServeFlags, shutdown), 0, "the executor shut down"},
    {"stop", T_BOOL, offsetof(ServeFlags, stop), 0,
     "the hot wait's entities changed: serve() returns to Python"},
    {NULL, 0, 0, 0, NULL},
};

static PyTypeObject ServeFlagsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_runtime._rclhot.ServeFlags",
    .tp_basicsize = sizeof(ServeFlags),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "ServeFlags(): what ends serve() (shutdown, stop), both False at first.",
    .tp_new = PyType_GenericNew,
    .tp_members = ServeFlags_members,
};

/* Take one message (or all, if drain) of sub and call back; 1 go on, 0 stop (the entities
 * changed), -1 error. */
static int take_and_call(const ServeFlags *flags, rcl_subscription_t *sub, PyObject *callback,
                         PyObject *writers, int drain)
{
    do {
        PyObject *msg = take_bytes(sub, writers);
        if (msg == NULL) {
            return -1;
        }
        if (msg == Py_None) {
            Py_DECREF(msg);
            return 1;
        }
        PyObject *r = PyObject_CallOneArg(callback, msg);
        Py_DECREF(msg);
        if (r == NULL) {
            return -1;
        }
        Py_DECREF(r);
        if (flags->stop) {
            return 0;
        }
    } while (drain);
    return 1;
}

/* take_and_call() on the subscription whose rcl pointer is item, its writers (None: any)
 * checked by writers_args() before the loop. */
static int serve_reader(const ServeFlags *flags, PyObject *item, PyObject *callback,
                        PyObject *writers, int drain)
{
    rcl_subscription_t *sub = as_pointer(item);
    return sub == NULL ? -1 : take_and_call(flags, sub, callback,
                                            writers == Py_None ? NULL : writers, drain);
}

/* Every item of writers is None or a bound WriterSet, one per subscription. */
static int writers_args(PyObject *writers, Py_ssize_t n)
{
    if (PyTuple_GET_SIZE(writers) != n) {
        PyErr_SetString(PyExc_ValueError, "one writer set (or None) per subscription");
        return 0;
    }
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *w;
        if (!writerset_arg(writers_api, PyTuple_GET_ITEM(writers, i), &w)) {
            return 0;
        }
    }
    return 1;
}

PyDoc_STRVAR(serve_doc,
"serve(flags, wait_set_ptr, subscriptions, timers, guards, deadline_ns, callbacks,\n"
"      lazy, lazy_callbacks[, writers, lazy_writers]) -> (subs, timers, guards) | None\n\n"
"The hot wait of wait(), repeated until the executor has to act in Python. After each\n"
"wait the lazy readers (rcl pointers) are drained into their callbacks, then each ready\n"
"subscription gives one message to its callback (callbacks: aligned with subscriptions;\n"
"None where Python takes). Returns the ready indices, as wait() does and with nothing\n"
"served, when a timer or a guard condition is ready or a ready subscription has no\n"
"callback here; None at deadline_ns (CLOCK_MONOTONIC, time.monotonic_ns), when\n"
"flags.shutdown, or when a callback set flags.stop (the executor's entities or its lazy\n"
"readers changed); flags is a ServeFlags. writers and lazy_writers: per subscription\n"
"the WriterSet its samples are checked against (as take() does), or None.");

static PyObject *serve(PyObject *self, PyObject *args)
{
    PyObject *flags_obj, *subs, *timers, *guards, *callbacks, *lazy, *lazy_callbacks;
    PyObject *writers = NULL, *lazy_writers = NULL;
    unsigned long long ws_ptr;
    long long deadline_ns;
    if (!PyArg_ParseTuple(args, "O!KO!O!O!LO!O!O!|O!O!", &ServeFlagsType, &flags_obj, &ws_ptr,
                          &PyTuple_Type, &subs,
                          &PyTuple_Type, &timers, &PyTuple_Type, &guards, &deadline_ns,
                          &PyTuple_Type, &callbacks, &PyTuple_Type, &lazy, &PyTuple_Type,
                          &lazy_callbacks, &PyTuple_Type, &writers, &PyTuple_Type,
                          &lazy_writers)) {
        return NULL;
    }
    if ((writers != NULL && !writers_args(writers, PyTuple_GET_SIZE(subs)))
            || (lazy_writers != NULL && !writers_args(lazy_writers, PyTuple_GET_SIZE(lazy)))) {
        return NULL;
    }
    if (PyTuple_GET_SIZE(callbacks) != PyTuple_GET_SIZE(subs)
            || PyTuple_GET_SIZE(lazy_callbacks) != PyTuple_GET_SIZE(lazy)) {
        PyErr_SetString(PyExc_ValueError, "one callback per subscription");
        return NULL;
    }
    const ServeFlags *flags = (const ServeFlags *)flags_obj;
    rcl_wait_set_t *ws = (rcl_wait_set_t *)(uintptr_t)ws_ptr;
    for (;;) {
        struct timespec now;
        clock_gettime(CLOCK_MONOTONIC, &now);
        long long now_ns = (long long)now.tv_sec * 1000000000LL + now.tv_nsec;
        if (now_ns >= deadline_ns || flags->shutdown) { /* shut down: no wait at all */
            Py_RETURN_NONE;
        }
        int timed_out;
        if (!fill_and_wait(ws, subs, timers, guards, deadline_ns - now_ns, &timed_out)) {
            return NULL;
        }
        if (flags->shutdown) {
            Py_RETURN_NONE;
        }
        if (!timed_out) {
            int python = 0;
            for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(timers) && !python; ++i) {
                python = ws->timers[i] != NULL;
            }
            for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(guards) && !python; ++i) {
                python = ws->guard_conditions[i] != NULL;
            }
            for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(subs) && !python; ++i) {
                python = ws->subscriptions[i] != NULL && PyTuple_GET_ITEM(callbacks, i) == Py_None;
            }
            if (python) {
                return ready_triple(ws, subs, timers, guards);
            }
        }
        for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(lazy); ++i) {
            int r = serve_reader(flags, PyTuple_GET_ITEM(lazy, i),
                                 PyTuple_GET_ITEM(lazy_callbacks, i),
                                 lazy_writers ? PyTuple_GET_ITEM(lazy_writers, i) : Py_None,
                                 1);
            if (r < 0) {
                return NULL;
            }
            if (r == 0) {
                Py_RETURN_NONE;
            }
        }
        if (timed_out) {
            continue;
        }
        /* The ready entries first: a callback may wait on ws's arrays no more, but the
         * indices must be read before anything else runs. */
        Py_ssize_t n = PyTuple_GET_SIZE(subs);
        Py_ssize_t ready[64];
        Py_ssize_t count = 0;
        for (Py_ssize_t i = 0; i < n && count < 64; ++i) {
            if (ws->subscriptions[i] != NULL) {
                ready[count++] = i;
            }
        }
        for (Py_ssize_t k = 0; k < count; ++k) {
            int r = serve_reader(flags, PyTuple_GET_ITEM(subs, ready[k]),
                                 PyTuple_GET_ITEM(callbacks, ready[k]),
                                 writers ? PyTuple_GET_ITEM(writers, ready[k]) : Py_None, 0);
            if (r < 0) {
                return NULL;
            }
            if (r == 0) {
                Py_RETURN_NONE;
            }
        }
    }
}

PyDoc_STRVAR(set_error_type_doc,
"set_error_type(exception_type)\n\nThe exception raised for an rcl error (rclpy's RCLError).");

static PyObject *set_error_type(PyObject *self, PyObject *arg)
{
    if (!PyType_Check(arg) || !PyType_IsSubtype((PyTypeObject *)arg,
                                                (PyTypeObject *)PyExc_Exception)) {
        PyErr_SetString(PyExc_TypeError, "an exception type is required");
        return NULL;
    }
    Py_INCREF(arg);
    Py_XSETREF(rcl_error_type, arg);
    Py_RETURN_NONE;
}

PyDoc_STRVAR(bind_writers_doc,
"bind_writers(api)\n\nThe WriterSet type and check take() and serve() use (_writers.API).");

static PyObject *bind_writers(PyObject *self, PyObject *arg)
{
    if (!writerset_bind(&writers_api, arg)) {
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"wait", hot_wait, METH_VARARGS, wait_doc},
    {"poll", cold_poll, METH_VARARGS, poll_doc},
    {"take", take_serialized, METH_VARARGS, take_doc},
    {"bind_writers", bind_writers, METH_O, bind_writers_doc},
    {"serve", serve, METH_VARARGS, serve_doc},
    {"set_error_type", set_error_type, METH_O, set_error_type_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rclhot",
    "LeanExecutor's hot wait and serialized take over rcl (see the file's comment).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__rclhot(void)
{
    if (PyType_Ready(&ServeFlagsType) < 0) {
        return NULL;
    }
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddObjectRef(m, "ServeFlags", (PyObject *)&ServeFlagsType) < 0) {
        Py_CLEAR(m);
    }
    return m;
}
