/*
 * Raw readers' Python callbacks run in Fast DDS's receive thread, under the GIL: the
 * ``receive_thread_ticks`` protocol of LeanExecutor (runtime.py). See receive_thread.py for
 * what it is for and how it is tested.
 *
 * attach() registers on_message as each reader's on-new-message callback (rmw's listener,
 * called in the Fast DDS thread that received the message). It takes each message (without
 * the GIL) and, unless the executor has paused it, takes the GIL and calls the reader's
 * callback with the bytes. pause() (executor thread, before it runs any callback of the
 * node) waits for a callback under way to end; messages arriving while paused are queued,
 * and resume() runs their callbacks in the calling thread, in arrival order, before it lets
 * the receive thread call them again. So no two callbacks of the node ever run at once.
 *
 * Locks: self->lock is never held while this code waits for the GIL, so the executor thread
 * may take self->lock with the GIL held; pause() releases the GIL while it waits.
 * An exception raised by a callback in the receive thread is kept (raise_failure()), the
 * guard condition given to attach() is triggered so that the executor wakes and raises it,
 * and from then on every message is queued. A message for a callback while this thread runs
 * one (in one process Fast DDS delivers a publish in the publishing thread) is queued and
 * the executor woken the same way: callbacks never nest. Written by hand: rclpy has no
 * such path.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <pthread.h>
#include <rcl/error_handling.h>
#include <rcl/guard_condition.h>
#include <rcl/subscription.h>
#include <rcutils/allocator.h>
#include <rmw/serialized_message.h>
#include <stdlib.h>
#include <string.h>

#include "_writerset.h"

#define MAX_READERS 64
#define QUEUE 512   /* messages kept while paused; the oldest is dropped beyond (counted) */
#define LOCAL 1024  /* bytes copied on the stack; larger messages are copied to the heap */

typedef struct Calls Calls;

typedef struct {
    Calls *owner;
    const rcl_subscription_t *sub;
    PyObject *callback;              /* bytes -> None */
    PyObject *writers;               /* the WriterSet its samples must pass, or NULL */
    rcl_serialized_message_t msg;    /* rcl's take buffer of this reader (self->lock held) */
    int index;
} Reader;

static const WriterSetApi *writers_api = NULL; /* bind_writers() */

typedef struct {
    int reader;
    size_t len, cap;
    unsigned char *buf;
} Queued;

struct Calls {
    PyObject_HEAD
    pthread_mutex_t lock;
    pthread_cond_t idle;             /* busy fell to 0 */
    Reader readers[MAX_READERS];
    int n, attached, paused, busy, failed;
    const rcl_guard_condition_t *guard;
    Queued queue[QUEUE];
    int head, count;
    PyObject *failure;               /* the exception a callback raised in the receive thread */
    long long called, queued, dropped, errors;
};

/* The thread state of a Fast DDS thread is made once and kept (PyGILState counts it), so
 * that each message costs a GIL acquisition, not a thread state's creation. */
static __thread int thread_known = 0;
/* Set while this thread runs a callback from on_message (pause and detach would wait for it). */
static __thread int in_callback = 0;

static PyGILState_STATE ensure_gil(void)
{
    if (!thread_known) {
        thread_known = 1;
        if (PyGILState_GetThisThreadState() == NULL) {
            PyGILState_Ensure();
            PyEval_SaveThread();
        }
    }
    return PyGILState_Ensure();
}

static void trigger_guard(Calls *self)
{
    if (self->guard != NULL
            && rcl_trigger_guard_condition((rcl_guard_condition_t *)self->guard) != RCL_RET_OK) {
        rcl_reset_error();
        self->errors++;
    }
}

/* Queue a copy of the message for resume() (self->lock held). */
static void enqueue(Calls *self, int reader, const unsigned char *buf, size_t len)
{
    if (self->count == QUEUE) {
        self->head = (self->head + 1) % QUEUE;
        self->count--;
        self->dropped++;
    }
    Queued *q = &self->queue[(self->head + self->count) % QUEUE];
    if (len > q->cap) {
        unsigned char *bigger = realloc(q->buf, len);
        if (bigger == NULL) { self->dropped++; return; }
        q->buf = bigger;
        q->cap = len;
    }
    memcpy(q->buf, buf, len);
    q->len = len;
    q->reader = reader;
    self->count++;
    self->queued++;
}

/* Call the reader's callback on the message, GIL held: 0 if it raised (kept as failure). */
static int call(Calls *self, Reader *r, const unsigned char *buf, size_t len)
{
    PyObject *bytes = PyBytes_FromStringAndSize((const char *)buf, (Py_ssize_t)len);
    PyObject *result = bytes ? PyObject_CallOneArg(r->callback, bytes) : NULL;
    Py_XDECREF(bytes);
    if (result != NULL) {
        Py_DECREF(result);
        return 1;
    }
    return 0;
}

static void keep_failure(Calls *self)
{
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    if (value != NULL && tb != NULL) { PyException_SetTraceback(value, tb); }
    Py_XDECREF(type);
    Py_XDECREF(tb);
    if (self->failure == NULL) {
        self->failure = value;
    } else {
        Py_XDECREF(value);
    }
}

static void on_message(const void *user_data, size_t number_of_events)
{
    Reader *r = (Reader *)user_data;
    Calls *self = r->owner;
    (void)number_of_events;
    unsigned char local[LOCAL];
    for (int i = 0; i < 64; ++i) { /* rmw calls again for the rest */
        pthread_mutex_lock(&self->lock);
        if (!self->attached) { pthread_mutex_unlock(&self->lock); return; }
        rmw_message_info_t info = rmw_get_zero_initialized_message_info();
        rcl_ret_t ret = rcl_take_serialized_message(r->sub, &r->msg, &info, NULL);
        if (ret != RCL_RET_OK) {
            if (ret != RCL_RET_SUBSCRIPTION_TAKE_FAILED) { self->errors++; }
            rcl_reset_error();
            pthread_mutex_unlock(&self->lock);
            return;
        }
        if (r->writers != NULL && !writers_api->admit(r->writers, info.publisher_gid.data)) {
            pthread_mutex_unlock(&self->lock); /* a foreign writer's: dropped, counted there */
            continue;
        }
        size_t len = r->msg.buffer_length;
        if (self->paused || self->failed || in_callback || _Py_IsFinalizing()) {
            /* paused: resume() calls it back. Within a callback of this thread (a publish
             * delivered in-process at once), or failed: the executor wakes for it. */
            enqueue(self, r->index, r->msg.buffer, len);
            if (!self->paused) { trigger_guard(self); }
            pthread_mutex_unlock(&self->lock);
            continue;
        }
        unsigned char *buf = len <= LOCAL ? local : malloc(len);
        if (buf == NULL) {
            self->dropped++;
            pthread_mutex_unlock(&self->lock);
            continue;
        }
        memcpy(buf, r->msg.buffer, len);
        self->busy++;
        self->called++;
        pthread_mutex_unlock(&self->lock);

        PyGILState_STATE gil = ensure_gil();
        in_callback = 1;
        int ok = call(self, r, buf, len);
        in_callback = 0;
        if (!ok) { keep_failure(self); }
        PyGILState_Release(gil);
        if (buf != local) { free(buf); }

        pthread_mutex_lock(&self->lock);
        if (!ok) {
            self->failed = 1;
            trigger_guard(self);
        }
        if (--self->busy == 0) { pthread_cond_broadcast(&self->idle); }
        pthread_mutex_unlock(&self->lock);
    }
}

/* ------------------------------------------------------------------------------------- */

static PyObject *Calls_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{
    Calls *self = (Calls *)type->tp_alloc(type, 0);
    if (self == NULL) { return NULL; }
    pthread_mutex_init(&self->lock, NULL);
    pthread_cond_init(&self->idle, NULL);
    return (PyObject *)self;
}

static int Calls_traverse(Calls *self, visitproc visit, void *arg)
{
    for (int i = 0; i < self->n; ++i) {
        Py_VISIT(self->readers[i].callback);
        Py_VISIT(self->readers[i].writers);
    }
    Py_VISIT(self->failure);
    return 0;
}

static int Calls_clear(Calls *self)
{
    if (!self->attached) {
        for (int i = 0; i < self->n; ++i) {
            Py_CLEAR(self->readers[i].callback);
            Py_CLEAR(self->readers[i].writers);
        }
    }
    Py_CLEAR(self->failure);
    return 0;
}

static void release_readers(Calls *self)
{
    for (int i = 0; i < self->n; ++i) {
        Reader *r = &self->readers[i];
        if (r->msg.buffer != NULL && rmw_serialized_message_fini(&r->msg) != RMW_RET_OK) {
            rcl_reset_error();
        }
        r->msg = rmw_get_zero_initialized_serialized_message();
        Py_CLEAR(r->callback);
        Py_CLEAR(r->writers);
    }
    self->n = 0;
}

static void Calls_dealloc(Calls *self)
{
    PyObject_GC_UnTrack(self);
    release_readers(self); /* never attached here: attach() holds a reference */
    for (int i = 0; i < QUEUE; ++i) { free(self->queue[i].buf); }
    Py_CLEAR(self->failure);
    pthread_cond_destroy(&self->idle);
    pthread_mutex_destroy(&self->lock);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static void unregister(Calls *self, int upto)
{
    Py_BEGIN_ALLOW_THREADS /* rmw waits for a callback under way, which may wait for the GIL */
    for (int i = 0; i < upto; ++i) {
        if (rcl_subscription_set_on_new_message_callback(self->readers[i].sub, NULL, NULL)
                != RCL_RET_OK) {
            rcl_reset_error();
        }
    }
    Py_END_ALLOW_THREADS
}

PyDoc_STRVAR(attach_doc,
"attach(subscription_ptrs, callbacks, guard_ptr[, writers]) -> bool\n\n"
"Run each reader's callback (bytes -> None) in the receive thread from now on; False if\n"
"rmw cannot (nothing attached then). The readers must outlive detach(). writers: per\n"
"reader a WriterSet (bind_writers) whose check its samples must pass, or None.");

static PyObject *Calls_attach(Calls *self, PyObject *args)
{
    PyObject *subs, *callbacks, *guard_ptr, *writers = NULL;
    if (!PyArg_ParseTuple(args, "O!O!O|O!", &PyTuple_Type, &subs, &PyTuple_Type, &callbacks,
                          &guard_ptr, &PyTuple_Type, &writers)) {
        return NULL;
    }
    if (self->attached) { Py_RETURN_TRUE; }
    Py_ssize_t n = PyTuple_GET_SIZE(subs);
    if (n < 1 || n > MAX_READERS || PyTuple_GET_SIZE(callbacks) != n
            || (writers != NULL && PyTuple_GET_SIZE(writers) != n)) {
        PyErr_Format(PyExc_ValueError, "attach() takes 1 to %d readers and one callback "
                     "(and writer set) each", MAX_READERS);
        return NULL;
    }
    for (Py_ssize_t i = 0; writers != NULL && i < n; ++i) {
        PyObject *w;
        if (!writerset_arg(writers_api, PyTuple_GET_ITEM(writers, i), &w)) { return NULL; }
    }
    const rcl_guard_condition_t *guard = PyLong_AsVoidPtr(guard_ptr);
    if (guard == NULL) {
        if (!PyErr_Occurred()) { PyErr_SetString(PyExc_ValueError, "null guard pointer"); }
        return NULL;
    }
    release_readers(self); /* those of an earlier attach() */
    rcutils_allocator_t alloc = rcutils_get_default_allocator();
    for (Py_ssize_t i = 0; i < n; ++i) {
        Reader *r = &self->readers[i];
        const rcl_subscription_t *sub = PyLong_AsVoidPtr(PyTuple_GET_ITEM(subs, i));
        PyObject *cb = PyTuple_GET_ITEM(callbacks, i);
        if (sub == NULL || !rcl_subscription_is_valid(sub) || !PyCallable_Check(cb)) {
            rcl_reset_error();
            self->n = (int)i;
            release_readers(self);
            if (!PyErr_Occurred()) {
                PyErr_SetString(PyExc_ValueError, "attach() needs valid subscriptions and "
                                "callables");
            }
            return NULL;
        }
        r->owner = self;
        r->sub = sub;
        r->index = (int)i;
        r->msg = rmw_get_zero_initialized_serialized_message();
        Py_INCREF(cb);
        r->callback = cb;
        r->writers = NULL;
        if (writers != NULL && PyTuple_GET_ITEM(writers, i) != Py_None) {
            r->writers = Py_NewRef(PyTuple_GET_ITEM(writers, i));
        }
        self->n = (int)i + 1;
        if (rmw_serialized_message_init(&r->msg, 256, &alloc) != RMW_RET_OK) {
            rcl_reset_error();
            release_readers(self);
            return PyErr_NoMemory();
        }
    }
    pthread_mutex_lock(&self->lock);
    self->guard = guard;
    self->attached = 1; /* before the callbacks: rmw calls them at once for waiting messages */
    self->paused = 0;
    pthread_mutex_unlock(&self->lock);
    Py_INCREF(self); /* rmw holds pointers into self until detach() */
    int done = 0;
    for (; done < self->n; ++done) {
        rcl_ret_t ret;
        Reader *r = &self->readers[done];
        Py_BEGIN_ALLOW_THREADS /* rmw calls back at once, in this thread, for waiting ones */
        ret = rcl_subscription_set_on_new_message_callback(r->sub, on_message, r);
        Py_END_ALLOW_THREADS
        if (ret != RCL_RET_OK) { rcl_reset_error(); break; }
    }
    if (done < self->n) {
        unregister(self, done);
        pthread_mutex_lock(&self->lock);
        self->attached = 0;
        self->guard = NULL;
        pthread_mutex_unlock(&self->lock);
        release_readers(self);
        Py_DECREF(self);
        Py_RETURN_FALSE; /* this rmw cannot: the executor takes the messages */
    }
    Py_RETURN_TRUE;
}

PyDoc_STRVAR(detach_doc,
"detach()\n\n"
"Stop calling back in the receive thread (waits for a callback under way). Messages\n"
"queued while paused stay for take_queued().");

static PyObject *Calls_detach(Calls *self, PyObject *unused)
{
    if (!self->attached) { Py_RETURN_NONE; }
    if (in_callback) {
        PyErr_SetString(PyExc_RuntimeError, "detach() from a callback run in the receive thread");
        return NULL;
    }
    unregister(self, self->n);
    pthread_mutex_lock(&self->lock);
    self->attached = 0;
    self->guard = NULL;
    pthread_mutex_unlock(&self->lock);
    Py_BEGIN_ALLOW_THREADS /* a callback past its take may still be under way */
    pthread_mutex_lock(&self->lock);
    while (self->busy > 0) { pthread_cond_wait(&self->idle, &self->lock); }
    pthread_mutex_unlock(&self->lock);
    Py_END_ALLOW_THREADS
    for (int i = 0; i < self->n; ++i) {
        Reader *r = &self->readers[i];
        if (rmw_serialized_message_fini(&r->msg) != RMW_RET_OK) { rcl_reset_error(); }
        r->msg = rmw_get_zero_initialized_serialized_message();
    }
    Py_DECREF(self);
    Py_RETURN_NONE;
}

PyDoc_STRVAR(pause_doc,
"pause()\n\n"
"From now on queue the messages instead of calling back; returns once no callback is\n"
"under way in the receive thread (the GIL released meanwhile).");

static PyObject *Calls_pause(Calls *self, PyObject *unused)
{
    int nested = in_callback; /* from a callback here: that one is the one under way */
    Py_BEGIN_ALLOW_THREADS
    pthread_mutex_lock(&self->lock);
    self->paused = 1;
    while (self->busy > nested) { pthread_cond_wait(&self->idle, &self->lock); }
    pthread_mutex_unlock(&self->lock);
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

/* The oldest queued message as (reader index, bytes), or NULL with no error if none;
 * self->lock held. */
static PyObject *pop(Calls *self, int *reader)
{
    if (self->count == 0) { return NULL; }
    Queued *q = &self->queue[self->head];
    PyObject *bytes = PyBytes_FromStringAndSize((const char *)q->buf, (Py_ssize_t)q->len);
    if (bytes == NULL) { return NULL; }
    *reader = q->reader;
    self->head = (self->head + 1) % QUEUE;
    self->count--;
    return bytes;
}

PyDoc_STRVAR(resume_doc,
"resume()\n\n"
"Call back on the messages queued while paused, here and in arrival order, then let the\n"
"receive thread call back again. After a failure in the receive thread nothing is called\n"
"and everything stays queued (raise_failure()).");

static PyObject *Calls_resume(Calls *self, PyObject *unused)
{
    for (;;) {
        pthread_mutex_lock(&self->lock); /* GIL held: fine, the lock's holders never wait for it */
        if (self->failed) {
            pthread_mutex_unlock(&self->lock);
            Py_RETURN_NONE;
        }
        int reader = -1;
        PyObject *bytes = pop(self, &reader);
        if (bytes == NULL) {
            if (PyErr_Occurred()) { pthread_mutex_unlock(&self->lock); return NULL; }
            self->paused = 0;
            pthread_mutex_unlock(&self->lock);
            Py_RETURN_NONE;
        }
        PyObject *callback = reader < self->n ? self->readers[reader].callback : NULL;
        Py_XINCREF(callback);
        pthread_mutex_unlock(&self->lock);
        PyObject *result = callback ? PyObject_CallOneArg(callback, bytes) : Py_NewRef(Py_None);
        Py_XDECREF(callback);
        Py_DECREF(bytes);
        if (result == NULL) { return NULL; } /* still paused: the rest waits for the next resume */
        Py_DECREF(result);
    }
}

PyDoc_STRVAR(take_queued_doc,
"take_queued() -> list of (reader index, bytes)\n\n"
"The messages queued while paused (not called back), oldest first, and forget them.");

static PyObject *Calls_take_queued(Calls *self, PyObject *unused)
{
    PyObject *out = PyList_New(0);
    if (out == NULL) { return NULL; }
    pthread_mutex_lock(&self->lock);
    int reader;
    PyObject *bytes;
    while ((bytes = pop(self, &reader)) != NULL) {
        PyObject *item = Py_BuildValue("(iN)", reader, bytes);
        if (item == NULL || PyList_Append(out, item) < 0) {
            Py_XDECREF(item);
            pthread_mutex_unlock(&self->lock);
            Py_DECREF(out);
            return NULL;
        }
        Py_DECREF(item);
    }
    pthread_mutex_unlock(&self->lock);
    if (PyErr_Occurred()) { Py_DECREF(out); return NULL; }
    return out;
}

PyDoc_STRVAR(raise_failure_doc,
"raise_failure()\n\n"
"Raise the exception a callback raised in the receive thread, if one did.");

static PyObject *Calls_raise_failure(Calls *self, PyObject *unused)
{
    pthread_mutex_lock(&self->lock);
    PyObject *failure = self->failure;
    self->failure = NULL;
    pthread_mutex_unlock(&self->lock);
    if (failure == NULL) { Py_RETURN_NONE; }
    PyErr_Restore(Py_NewRef((PyObject *)Py_TYPE(failure)), failure,
                  PyException_GetTraceback(failure));
    return NULL;
}

static PyObject *Calls_get_attached(Calls *self, void *closure)
{
    return PyBool_FromLong(self->attached);
}

static PyObject *Calls_get_counts(Calls *self, void *closure)
{
    pthread_mutex_lock(&self->lock);
    PyObject *out = Py_BuildValue("(LLLLi)", self->called, self->queued, self->dropped,
                                  self->errors, self->failed);
    pthread_mutex_unlock(&self->lock);
    return out;
}

static PyGetSetDef Calls_getset[] = {
    {"attached", (getter)Calls_get_attached, NULL, "attach()ed and not detached", NULL},
    {"counts", (getter)Calls_get_counts, NULL,
     "(called in the receive thread, queued while paused, dropped, rcl errors, failed)", NULL},
    {NULL},
};

PyDoc_STRVAR(bind_writers_doc,
"bind_writers(api)\n\nThe WriterSet type and check attach() uses (_writers.API).");

static PyObject *bind_writers(PyObject *self, PyObject *arg)
{
    if (!writerset_bind(&writers_api, arg)) { return NULL; }
    Py_RETURN_NONE;
}

static PyMethodDef module_methods[] = {
    {"bind_writers", bind_writers, METH_O, bind_writers_doc},
    {NULL, NULL, 0, NULL},
};

static PyMethodDef Calls_methods[] = {
    {"attach", (PyCFunction)Calls_attach, METH_VARARGS, attach_doc},
    {"detach", (PyCFunction)Calls_detach, METH_NOARGS, detach_doc},
    {"pause", (PyCFunction)Calls_pause, METH_NOARGS, pause_doc},
    {"resume", (PyCFunction)Calls_resume, METH_NOARGS, resume_doc},
    {"take_queued", (PyCFunction)Calls_take_queued, METH_NOARGS, take_queued_doc},
    {"raise_failure", (PyCFunction)Calls_raise_failure, METH_NOARGS, raise_failure_doc},
    {NULL},
};

static PyTypeObject CallsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "lower_body_runtime._rxcalls.Calls",
    .tp_basicsize = sizeof(Calls),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "Calls(): raw readers' callbacks in Fast DDS's receive thread "
              "(receive_thread.py).",
    .tp_new = Calls_new,
    .tp_dealloc = (destructor)Calls_dealloc,
    .tp_traverse = (traverseproc)Calls_traverse,
    .tp_clear = (inquiry)Calls_clear,
    .tp_getset = Calls_getset,
    .tp_methods = Calls_methods,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rxcalls",
    "Raw readers' Python callbacks in Fast DDS's receive thread (receive_thread.py).", -1,
    module_methods,
};

PyMODINIT_FUNC PyInit__rxcalls(void)
{
    if (PyType_Ready(&CallsType) < 0) { return NULL; }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) { return NULL; }
    Py_INCREF(&CallsType);
    if (PyModule_AddObject(m, "Calls", (PyObject *)&CallsType) < 0) {
        Py_DECREF(&CallsType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
