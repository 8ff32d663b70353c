/*
 * fto_step.c — the CPython entry point of the per-sample step (module fto_fmi._fto_step): only the Python
 * glue around fto_live_step3 (fmu/src/fto_live.c), compiled together with the same core sources and flags as
 * fto_fmi/_fto_core, so both run the same C on the same data.
 *
 * A LiveStep wraps an fto_live context that fto_fmi/sample_step.py set up through the ctypes library
 * (fto_live_init, fto_live_add: it points at the robot tables and the observers' states, which Python keeps
 * alive) and the fixed output and message buffers. It holds a buffer view of each for its whole life, so
 * none of them can be freed or resized under it, and a reference to `keep`, the objects that own the memory
 * the context points at (robot tables, observer states). step(t, q, qd, tau) takes the sample's three rows as any
 * C-contiguous float64 buffers of n values (NumPy arrays: no copy) and writes the estimates into the output
 * buffer; it returns the core's status (0: done; otherwise sample_step.py reads fto_live_failed and the
 * message). The GIL is held throughout (the call is a few µs; no other thread may touch the buffers).
 *
 * Units: t s; q rad, q̇ rad/s, τ N·m (or the effort the robot's effort gain scales); estimates N·m.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <string.h>

#include "fto_live.h"

typedef struct {
    PyObject_HEAD
    Py_buffer ctx;   /* the fto_live context (writable, sizeof(fto_live) bytes) */
    Py_buffer out;   /* the estimates (writable, n_obs * n float64) */
    Py_buffer msg;   /* the message buffer (writable bytes) */
    int held;        /* views acquired: 0 none, 1 ctx, 2 ctx+out, 3 all */
    PyObject *keep;  /* what owns the memory the context points at (robot tables, observer states) */
    fto_live *lv;
    int n;
} LiveStep;

/* Whether a buffer's format is one float64 ("d", native or little-endian on this machine). */
static int is_float64(const Py_buffer *v)
{
    const char *f = v->format;
    if (v->itemsize != (Py_ssize_t)sizeof(double) || f == NULL)
        return 0;
    if (f[0] == '@' || f[0] == '=')
        ++f;
#if PY_LITTLE_ENDIAN
    else if (f[0] == '<')
        ++f;
#else
    else if (f[0] == '>' || f[0] == '!')
        ++f;
#endif
    return f[0] == 'd' && f[1] == '\0';
}

/* A C-contiguous float64 view of exactly `count` values of `obj` (flags: PyBUF_WRITABLE or 0), or -1 with
 * a TypeError / ValueError that names `what`. */
static int get_doubles(PyObject *obj, Py_buffer *view, Py_ssize_t count, int flags, const char *what)
{
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | flags) != 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s: need a C-contiguous%s float64 buffer of %zd values, got a %.100s "
                     "that does not give one", what, flags & PyBUF_WRITABLE ? " writable" : "", count,
                     Py_TYPE(obj)->tp_name);
        return -1;
    }
    if (!is_float64(view)) {
        PyErr_Format(PyExc_TypeError, "%s: need float64 values (buffer format 'd'), got format '%.20s' "
                     "(%zd-byte items)", what, view->format == NULL ? "B" : view->format, view->itemsize);
        PyBuffer_Release(view);
        return -1;
    }
    if (view->len != count * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s: need %zd values, got %zd", what, count,
                     view->len / (Py_ssize_t)sizeof(double));
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static void LiveStep_release(LiveStep *self)
{
    if (self->held >= 3)
        PyBuffer_Release(&self->msg);
    if (self->held >= 2)
        PyBuffer_Release(&self->out);
    if (self->held >= 1)
        PyBuffer_Release(&self->ctx);
    self->held = 0;
    self->lv = NULL;
    Py_CLEAR(self->keep);
}

static void LiveStep_dealloc(LiveStep *self)
{
    LiveStep_release(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int LiveStep_init(LiveStep *self, PyObject *args, PyObject *kwds)
{
    static char *names[] = {"ctx", "out", "msg", "keep", NULL};
    PyObject *ctx, *out, *msg, *keep = Py_None;
    fto_live *lv;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOO|O:LiveStep", names, &ctx, &out, &msg, &keep))
        return -1;
    LiveStep_release(self);
    Py_INCREF(keep);
    self->keep = keep;
    if (PyObject_GetBuffer(ctx, &self->ctx, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) != 0)
        return -1;
    self->held = 1;
    if (self->ctx.len != (Py_ssize_t)sizeof(fto_live)) {
        PyErr_Format(PyExc_ValueError, "LiveStep: the context has %zd bytes, an fto_live has %zu (the "
                     "extension and the core library are out of step: reinstall)", self->ctx.len,
                     sizeof(fto_live));
        LiveStep_release(self);
        return -1;
    }
    lv = (fto_live *)self->ctx.buf;
    if (lv->magic != FTO_LIVE_MAGIC || lv->n < 1 || lv->n > FTO_MAX_JOINTS || lv->n_obs < 1
        || lv->n_obs > FTO_LIVE_MAX_OBSERVERS || (lv->robot == NULL) == (lv->arm == NULL)) {
        PyErr_SetString(PyExc_ValueError, "LiveStep: the context is not an fto_live set up by fto_live_init "
                        "and fto_live_add with at least one observer");
        LiveStep_release(self);
        return -1;
    }
    if (get_doubles(out, &self->out, (Py_ssize_t)lv->n_obs * lv->n, PyBUF_WRITABLE, "out") != 0) {
        LiveStep_release(self);
        return -1;
    }
    self->held = 2;
    if (PyObject_GetBuffer(msg, &self->msg, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) != 0) {
        LiveStep_release(self);
        return -1;
    }
    self->held = 3;
    if (self->msg.len < 1) {
        PyErr_SetString(PyExc_ValueError, "LiveStep: the message buffer is empty");
        LiveStep_release(self);
        return -1;
    }
    self->lv = lv;
    self->n = lv->n;
    return 0;
}

/* step(t, q, qd, tau) -> int: one sample (see the file comment). */
static PyObject *LiveStep_step(LiveStep *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *what[3] = {"q", "qd", "tau"};
    Py_buffer row[3];
    double t;
    int i, k, rc;
    if (self->lv == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "LiveStep.step: not initialised");
        return NULL;
    }
    if (nargs != 4) {
        PyErr_Format(PyExc_TypeError, "LiveStep.step(t, q, qd, tau) takes 4 arguments, got %zd", nargs);
        return NULL;
    }
    t = PyFloat_AsDouble(args[0]);
    if (t == -1.0 && PyErr_Occurred())
        return NULL;
    for (i = 0; i < 3; ++i) {
        if (get_doubles(args[i + 1], &row[i], self->n, 0, what[i]) != 0) {
            for (k = 0; k < i; ++k)
                PyBuffer_Release(&row[k]);
            return NULL;
        }
    }
    rc = fto_live_step3(self->lv, t, (const double *)row[0].buf, (const double *)row[1].buf,
                        (const double *)row[2].buf, (double *)self->out.buf, (char *)self->msg.buf,
                        (size_t)self->msg.len);
    for (i = 0; i < 3; ++i)
        PyBuffer_Release(&row[i]);
    return PyLong_FromLong(rc);
}

static PyMethodDef LiveStep_methods[] = {
    {"step", (PyCFunction)(void (*)(void))LiveStep_step, METH_FASTCALL,
     "step(t, q, qd, tau) -> int: the robot terms and every observer of one sample (t s; q, qd, tau: "
     "C-contiguous float64 buffers of n values, no copy); the estimates go into the output buffer. "
     "Returns the core's status (0: done)."},
    {NULL, NULL, 0, NULL}
};

static PyTypeObject LiveStepType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "fto_fmi._fto_step.LiveStep",
    .tp_basicsize = sizeof(LiveStep),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "LiveStep(ctx, out, msg, keep=None): the per-sample step of an fto_live context (see fmu/src/python/fto_step.c)",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)LiveStep_init,
    .tp_dealloc = (destructor)LiveStep_dealloc,
    .tp_methods = LiveStep_methods,
};

static struct PyModuleDef fto_step_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "fto_fmi._fto_step",
    .m_doc = "The per-sample step of the compiled core through the CPython API (buffers, no copies).",
    .m_size = -1,
};

PyMODINIT_FUNC PyInit__fto_step(void)
{
    PyObject *m;
    if (PyType_Ready(&LiveStepType) < 0)
        return NULL;
    m = PyModule_Create(&fto_step_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&LiveStepType);
    if (PyModule_AddObject(m, "LiveStep", (PyObject *)&LiveStepType) < 0
        || PyModule_AddIntConstant(m, "CONTEXT_SIZE", (long)sizeof(fto_live)) < 0) {
        Py_DECREF(&LiveStepType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
