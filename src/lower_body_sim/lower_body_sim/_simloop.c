/*
 * The sim's compiled loop state (_simstate.h): the typed state the Python path uses too
 * (StepBarrier, ProbeRing, CommandLayout, StepCounter, BodyCache), on which the C effort
 * gate (_effortgate) and the C step (_nominalstep) work. Each type's Python twin is its
 * reference (test_sim_state.py).
 */
#include "_simstate.h"

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_simloop",
    "The sim's typed loop state in C (loop_state.py).", -1, NULL, NULL,
    NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__simloop(void)
{
    struct { const char *name; PyTypeObject *type; } types[] = {
        {"StepBarrier", &StepBarrierType}, {"ProbeRing", &ProbeRingType},
        {"CommandLayout", &CommandLayoutType}, {"StepCounter", &StepCounterType},
        {"BodyCache", &BodyCacheType},
    };
    size_t n = sizeof types / sizeof types[0];
    for (size_t i = 0; i < n; i++) {
        if (PyType_Ready(types[i].type) < 0) { return NULL; }
    }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) { return NULL; }
    for (size_t i = 0; i < n; i++) {
        if (PyModule_AddObjectRef(m, types[i].name, (PyObject *)types[i].type) < 0) {
            Py_DECREF(m);
            return NULL;
        }
    }
    return m;
}
