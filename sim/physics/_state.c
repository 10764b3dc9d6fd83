/* The car's state read straight from MjData's qpos, qvel and qacc, compiled: the closed
 * loop reads it once a control tick, and in Python (three array copies, the rotation, two
 * atan2, an asin) it cost 2.2 µs, here about 0.4. sim/car.py owns the meaning of every
 * field (VehicleState) and the indices; this only does the arithmetic, with the same
 * expressions in the same order as the Python it replaced, so traces are bit-identical.
 *
 * The arrays are held through the buffer protocol: MjData's arrays never move while the
 * MjData lives, and holding the views keeps it alive.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

typedef struct {
    PyObject_HEAD
    Py_buffer qpos, qvel, qacc;
    int held;  /* how many of the three views are held */
    Py_ssize_t i, j, steer[2], spin[4];
} Reader;

static void reader_release(Reader *r) {
    Py_buffer *views[3] = {&r->qpos, &r->qvel, &r->qacc};
    for (int k = 0; k < r->held; k++) PyBuffer_Release(views[k]);
    r->held = 0;
}

static void reader_dealloc(Reader *r) {
    reader_release(r);
    Py_TYPE(r)->tp_free((PyObject *)r);
}

static int hold(PyObject *array, Py_buffer *view, const char *name) {
    if (PyObject_GetBuffer(array, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    if (view->ndim != 1 || view->itemsize != 8 || view->format == NULL ||
        strcmp(view->format, "d") != 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a 1-D float64 array", name);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static int in_range(Py_ssize_t index, Py_ssize_t count, const char *name) {
    if (index < 0 || index >= count) {
        PyErr_Format(PyExc_IndexError, "%s index %zd is outside 0..%zd", name, index,
                     count - 1);
        return -1;
    }
    return 0;
}

static int reader_init(Reader *r, PyObject *args, PyObject *kwds) {
    static char *names[] = {"qpos", "qvel", "qacc", "qpos_index", "qvel_index", "steer_q",
                            "spin_v", NULL};
    PyObject *qpos, *qvel, *qacc;
    Py_ssize_t i, j, s0, s1, w0, w1, w2, w3;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOnn(nn)(nnnn)", names, &qpos, &qvel,
                                     &qacc, &i, &j, &s0, &s1, &w0, &w1, &w2, &w3))
        return -1;
    reader_release(r);
    if (hold(qpos, &r->qpos, "qpos")) return -1;
    r->held = 1;
    if (hold(qvel, &r->qvel, "qvel")) return -1;
    r->held = 2;
    if (hold(qacc, &r->qacc, "qacc")) return -1;
    r->held = 3;
    Py_ssize_t nq = r->qpos.shape[0], nv = r->qvel.shape[0];
    if (r->qacc.shape[0] != nv) {
        PyErr_SetString(PyExc_ValueError, "qacc and qvel differ in length");
        return -1;
    }
    if (in_range(i, nq - 6, "qpos") || in_range(j, nv - 5, "qvel") ||
        in_range(s0, nq, "steer_q") || in_range(s1, nq, "steer_q") ||
        in_range(w0, nv, "spin_v") || in_range(w1, nv, "spin_v") ||
        in_range(w2, nv, "spin_v") || in_range(w3, nv, "spin_v"))
        return -1;
    r->i = i;
    r->j = j;
    r->steer[0] = s0;
    r->steer[1] = s1;
    r->spin[0] = w0;
    r->spin[1] = w1;
    r->spin[2] = w2;
    r->spin[3] = w3;
    return 0;
}

/* read() -> (x, y, z, yaw, roll, pitch, vx, vy, yaw_rate, steering, lateral_accel,
 *            (spin_fl, spin_fr, spin_rl, spin_rr)): VehicleState's fields, in order. */
static PyObject *reader_read(Reader *r, PyObject *Py_UNUSED(ignored)) {
    if (r->held != 3) {
        PyErr_SetString(PyExc_RuntimeError, "the Reader was not initialised");
        return NULL;
    }
    const double *q = r->qpos.buf, *v = r->qvel.buf, *a = r->qacc.buf;
    const Py_ssize_t i = r->i, j = r->j;
    const double qw = q[i + 3], qx = q[i + 4], qy = q[i + 5], qz = q[i + 6];
    /* body axes in world coordinates (columns of the rotation matrix) */
    const double r00 = 1.0 - 2.0 * (qy * qy + qz * qz);
    const double r10 = 2.0 * (qx * qy + qw * qz);
    const double r20 = 2.0 * (qx * qz - qw * qy);
    const double r01 = 2.0 * (qx * qy - qw * qz);
    const double r11 = 1.0 - 2.0 * (qx * qx + qz * qz);
    const double r21 = 2.0 * (qy * qz + qw * qx);
    const double r22 = 1.0 - 2.0 * (qx * qx + qy * qy);
    const double wx = v[j], wy = v[j + 1], wz = v[j + 2];
    const double ax = a[j], ay = a[j + 1], az = a[j + 2];
    const double sine = r20 < -1.0 ? -1.0 : (r20 > 1.0 ? 1.0 : r20);
    const double fields[11] = {
        q[i], q[i + 1], q[i + 2],
        atan2(r10, r00),
        atan2(r21, r22),
        -asin(sine),
        r00 * wx + r10 * wy + r20 * wz,
        r01 * wx + r11 * wy + r21 * wz,
        v[j + 5],
        0.5 * (q[r->steer[0]] + q[r->steer[1]]),
        r01 * ax + r11 * ay + r21 * az,
    };
    PyObject *out = PyTuple_New(12);
    if (out == NULL) return NULL;
    for (int k = 0; k < 11; k++) {
        PyObject *f = PyFloat_FromDouble(fields[k]);
        if (f == NULL) {
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, k, f);
    }
    PyObject *spins = Py_BuildValue("(dddd)", v[r->spin[0]], v[r->spin[1]], v[r->spin[2]],
                                    v[r->spin[3]]);
    if (spins == NULL) {
        Py_DECREF(out);
        return NULL;
    }
    PyTuple_SET_ITEM(out, 11, spins);
    return out;
}

static PyMethodDef reader_methods[] = {
    {"read", (PyCFunction)reader_read, METH_NOARGS,
     "read() -> VehicleState's fields as a plain tuple"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject ReaderType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "sim.physics._state.Reader",
    .tp_basicsize = sizeof(Reader),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Reader(qpos, qvel, qacc, qpos_index, qvel_index, steer_q, spin_v): the car's "
              "state from MjData's arrays.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)reader_init,
    .tp_dealloc = (destructor)reader_dealloc,
    .tp_methods = reader_methods,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_state", "Compiled state reading for sim.physics.car.Car.", -1, NULL,
};

PyMODINIT_FUNC PyInit__state(void) {
    if (PyType_Ready(&ReaderType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&ReaderType);
    if (PyModule_AddObject(m, "Reader", (PyObject *)&ReaderType) < 0) {
        Py_DECREF(&ReaderType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
