/*
 * The hot wait of LeanExecutor (runtime.py) over rcl's C API, and the take and publish of
 * serialized messages it serves.
 *
 * Why this exists (issue 6): with seven processes taking turns on two cores, every wake-up
 * of a node starts on cold caches, and the Python around rcl's calls (filling the wait set
 * entity by entity through rclpy's binding, one Python list of pointers per entity kind,
 * a dict of message-info timestamps built and thrown away per take) costs several times its
 * warm figure. Here one call fills rclpy's own wait set, waits with the GIL released and
 * returns the indices of what is ready; one call takes a serialized message as bytes; one
 * call polls the cold tier (services, clients, QoS events).
 *
 * Written by hand because rclpy has no such path; kept to these four calls. Everything is
 * rcl's public API (rcl/wait.h, rcl/subscription.h, rcl/publisher.h); the handles are
 * rclpy's (their ``pointer``), owned and kept alive by the executor, which collects its
 * lists again whenever a node creates or destroys an entity. Nothing here decides anything.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <rcl/error_handling.h>
#include <rcl/publisher.h>
#include <rcl/subscription.h>
#include <rcl/wait.h>
#include <rcutils/allocator.h>
#include <rmw/serialized_message.h>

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
    if (ws == NULL || !rcl_wait_set_is_valid(ws)) {
        PyErr_SetString(rcl_error_type ? rcl_error_type : PyExc_RuntimeError,
                        "wait set is not valid");
        return NULL;
    }
    if (rcl_wait_set_clear(ws) != RCL_RET_OK) {
        return raise_rcl("rcl_wait_set_clear");
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(subs); ++i) {
        const rcl_subscription_t *s = as_pointer(PyTuple_GET_ITEM(subs, i));
        if (s == NULL) {
            return NULL;
        }
        if (rcl_wait_set_add_subscription(ws, s, NULL) != RCL_RET_OK) {
            return raise_rcl("rcl_wait_set_add_subscription");
        }
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(timers); ++i) {
        const rcl_timer_t *t = as_pointer(PyTuple_GET_ITEM(timers, i));
        if (t == NULL) {
            return NULL;
        }
        if (rcl_wait_set_add_timer(ws, t, NULL) != RCL_RET_OK) {
            return raise_rcl("rcl_wait_set_add_timer");
        }
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(guards); ++i) {
        const rcl_guard_condition_t *g = as_pointer(PyTuple_GET_ITEM(guards, i));
        if (g == NULL) {
            return NULL;
        }
        if (rcl_wait_set_add_guard_condition(ws, g, NULL) != RCL_RET_OK) {
            return raise_rcl("rcl_wait_set_add_guard_condition");
        }
    }
    rcl_ret_t ret;
    Py_BEGIN_ALLOW_THREADS
    ret = rcl_wait(ws, timeout_ns);
    Py_END_ALLOW_THREADS
    if (ret == RCL_RET_TIMEOUT) {
        rcl_reset_error();
        return Py_BuildValue("(()()())");
    }
    if (ret != RCL_RET_OK) {
        return raise_rcl("rcl_wait");
    }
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
"take(subscription_ptr) -> bytes | None\n\n"
"Take one serialized message from the subscription (None if it has none).");

static PyObject *take_serialized(PyObject *self, PyObject *arg)
{
    rcl_subscription_t *sub = as_pointer(arg);
    if (sub == NULL) {
        return NULL;
    }
    if (!take_buffer_ready) {
        take_buffer = rmw_get_zero_initialized_serialized_message();
        rcutils_allocator_t allocator = rcutils_get_default_allocator();
        if (rmw_serialized_message_init(&take_buffer, 256, &allocator) != RMW_RET_OK) {
            return raise_rcl("rmw_serialized_message_init");
        }
        take_buffer_ready = 1;
    }
    rmw_message_info_t info = rmw_get_zero_initialized_message_info();
    rcl_ret_t ret = rcl_take_serialized_message(sub, &take_buffer, &info, NULL);
    if (ret == RCL_RET_SUBSCRIPTION_TAKE_FAILED) {
        rcl_reset_error();
        Py_RETURN_NONE;
    }
    if (ret != RCL_RET_OK) {
        return raise_rcl("rcl_take_serialized_message");
    }
    return PyBytes_FromStringAndSize((const char *)take_buffer.buffer,
                                     (Py_ssize_t)take_buffer.buffer_length);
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

static PyMethodDef methods[] = {
    {"wait", hot_wait, METH_VARARGS, wait_doc},
    {"poll", cold_poll, METH_VARARGS, poll_doc},
    {"take", take_serialized, METH_O, take_doc},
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
    return PyModule_Create(&module);
}
