/* The projector's per-tick walks, compiled: the local projection of a point onto the
 * sampled centreline and the lateral offset of the path along a direction, both walking
 * the polyline from a hint (tracks/projection.py explains the geometry and owns the
 * global search and the fallbacks).
 *
 * Written in C because the closed loop calls these three times a control tick: in Python
 * they cost 1.6 µs each, here about 0.2 (mostly the call). The arithmetic is the same
 * expressions in the same order as the Python reference this replaced, in IEEE double
 * without contraction (-ffp-contract=off), and angle wrapping follows Python's float
 * modulo, so traces are bit-identical to it.
 *
 * No MuJoCo here: tracks/ never depends on the simulator.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define MAX_WALK 400

static const double PI_ = 3.141592653589793;
static const double TAU_ = 6.283185307179586;

typedef struct {
    PyObject_HEAD
    double *x, *y, *heading, *kappa, *s;
    Py_ssize_t n;
    int closed;
    double length;
} Walker;

/* Python's float modulo: the result takes the divisor's sign (CPython's float_rem). */
static double py_mod(double v, double w) {
    double m = fmod(v, w);
    if (m != 0.0) {
        if ((w < 0.0) != (m < 0.0)) m += w;
    } else {
        m = copysign(0.0, w);
    }
    return m;
}

static Py_ssize_t clamp_index(const Walker *w, Py_ssize_t i) {
    if (w->closed) {
        Py_ssize_t r = i % w->n;
        return r < 0 ? r + w->n : r;
    }
    return i < 0 ? 0 : (i > w->n - 2 ? w->n - 2 : i);
}

static int read_floats(PyObject *seq, Py_ssize_t n, double **out, const char *name) {
    PyObject *fast = PySequence_Fast(seq, name);
    if (fast == NULL) return -1;
    if (PySequence_Fast_GET_SIZE(fast) != n) {
        PyErr_Format(PyExc_ValueError, "%s has %zd samples, expected %zd", name,
                     PySequence_Fast_GET_SIZE(fast), n);
        Py_DECREF(fast);
        return -1;
    }
    double *buf = PyMem_Malloc((size_t)n * sizeof(double));
    if (buf == NULL) {
        Py_DECREF(fast);
        PyErr_NoMemory();
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(fast);
    for (Py_ssize_t k = 0; k < n; k++) {
        buf[k] = PyFloat_AsDouble(items[k]);
        if (buf[k] == -1.0 && PyErr_Occurred()) {
            PyMem_Free(buf);
            Py_DECREF(fast);
            return -1;
        }
    }
    Py_DECREF(fast);
    *out = buf;
    return 0;
}

static void walker_dealloc(Walker *w) {
    PyMem_Free(w->x);
    PyMem_Free(w->y);
    PyMem_Free(w->heading);
    PyMem_Free(w->kappa);
    PyMem_Free(w->s);
    Py_TYPE(w)->tp_free((PyObject *)w);
}

static int walker_init(Walker *w, PyObject *args, PyObject *kwds) {
    static char *names[] = {"x", "y", "heading", "kappa", "s", "closed", "length", NULL};
    PyObject *x, *y, *heading, *kappa, *s;
    int closed;
    double length;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOOOpd", names, &x, &y, &heading,
                                     &kappa, &s, &closed, &length))
        return -1;
    Py_ssize_t n = PySequence_Size(x);
    if (n < 0) return -1;
    if (n < 2) {
        PyErr_SetString(PyExc_ValueError, "a centreline needs at least 2 samples");
        return -1;
    }
    if (w->x != NULL) {
        PyErr_SetString(PyExc_RuntimeError, "a Walker is initialised once");
        return -1;
    }
    if (read_floats(x, n, &w->x, "x") || read_floats(y, n, &w->y, "y") ||
        read_floats(heading, n, &w->heading, "heading") ||
        read_floats(kappa, n, &w->kappa, "kappa") || read_floats(s, n, &w->s, "s"))
        return -1;
    w->n = n;
    w->closed = closed;
    w->length = length;
    return 0;
}

static int parse_query(PyObject *const *args, Py_ssize_t nargs, const char *name,
                       double *x, double *y, double *heading, Py_ssize_t *hint) {
    if (nargs != 4) {
        PyErr_Format(PyExc_TypeError, "%s takes x, y, heading, hint (%zd given)", name,
                     nargs);
        return -1;
    }
    *x = PyFloat_AsDouble(args[0]);
    *y = PyFloat_AsDouble(args[1]);
    *heading = PyFloat_AsDouble(args[2]);
    *hint = PyNumber_AsSsize_t(args[3], PyExc_OverflowError);
    return PyErr_Occurred() ? -1 : 0;
}

/* project(x, y, heading, hint) -> (s, lateral_offset, heading_error, index), or None
 * when the walk from the hint does not find the foot within MAX_WALK chords. */
static PyObject *walker_project(Walker *w, PyObject *const *args, Py_ssize_t nargs) {
    double x, y, heading;
    Py_ssize_t hint;
    if (parse_query(args, nargs, "project", &x, &y, &heading, &hint)) return NULL;
    const double *X = w->x, *Y = w->y;
    const Py_ssize_t n = w->n, last = n - 2;
    const int closed = w->closed;
    Py_ssize_t i = clamp_index(w, hint), j = 0;
    int moved = 0, found = 0;
    double t = 0.0, ax = 0.0, ay = 0.0, dx = 0.0, dy = 0.0, h2 = 0.0;
    for (int k = 0; k < MAX_WALK; k++) {
        j = i + 1 < n ? i + 1 : 0;
        ax = X[i];
        ay = Y[i];
        dx = X[j] - ax;
        dy = Y[j] - ay;
        h2 = dx * dx + dy * dy;
        t = ((x - ax) * dx + (y - ay) * dy) / h2;
        if (t < 0.0 && moved <= 0 && (closed || i > 0)) {
            i = i > 0 ? i - 1 : n - 1;
            moved = -1;
            continue;
        }
        if (t > 1.0 && moved >= 0 && (closed || i < last)) {
            i = j;
            moved = 1;
            continue;
        }
        found = 1;
        break;
    }
    if (!found) Py_RETURN_NONE;
    if (moved && (t < 0.0 || t > 1.0) && (closed || (0 < i && i < n - 2)))
        t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);  /* in the wedge outside a vertex */
    /* One Newton step onto the normal of the smooth curve, whose heading turns linearly
     * along the chord. */
    const double psi_i = w->heading[i];
    const double turn = py_mod(w->heading[j] - psi_i + PI_, TAU_) - PI_;
    const double rx = x - ax, ry = y - ay;
    const double psi = psi_i + turn * t;
    const double cx = cos(psi), cy = sin(psi);
    double ex = rx - t * dx, ey = ry - t * dy;
    t -= (ex * cx + ey * cy) / (-(dx * cx + dy * cy) + turn * (ey * cx - ex * cy));
    const double tc = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    const double psi_path = psi_i + turn * t;
    ex = rx - t * dx;
    ey = ry - t * dy;
    const double kappa = w->kappa[i] + (w->kappa[j] - w->kappa[i]) * tc;
    double offset = ey * cos(psi_path) - ex * sin(psi_path);
    offset -= 0.5 * kappa * h2 * tc * (1.0 - tc);  /* the chord's sagitta */
    double s = w->s[i] + t * sqrt(h2);
    if (closed) s = py_mod(s, w->length);
    const double dpsi = py_mod(heading - psi_path + PI_, TAU_) - PI_;
    PyObject *out = PyTuple_New(4);
    if (out == NULL) return NULL;
    PyObject *items[4] = {PyFloat_FromDouble(s), PyFloat_FromDouble(offset),
                          PyFloat_FromDouble(dpsi), PyLong_FromSsize_t(i)};
    for (int k = 0; k < 4; k++) {
        if (items[k] == NULL) {
            for (int m = k + 1; m < 4; m++) Py_XDECREF(items[m]);
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, k, items[k]);
    }
    return out;
}

/* offset_along(x, y, heading, hint) -> (offset, index), or None when the lateral line
 * does not meet the path within MAX_WALK chords of the hint. */
static PyObject *walker_offset_along(Walker *w, PyObject *const *args, Py_ssize_t nargs) {
    double x, y, heading;
    Py_ssize_t hint;
    if (parse_query(args, nargs, "offset_along", &x, &y, &heading, &hint)) return NULL;
    const double ex = cos(heading), ey = sin(heading);
    const double *X = w->x, *Y = w->y;
    const Py_ssize_t n = w->n, last = n - 2;
    const int closed = w->closed;
    Py_ssize_t i = clamp_index(w, hint), j = 0;
    double g_i = (X[i] - x) * ex + (Y[i] - y) * ey;  /* how far ahead along the axis */
    double g_j = 0.0;
    int found = 0;
    for (int k = 0; k < MAX_WALK; k++) {
        if (g_i > 0.0 && (closed || i > 0)) {
            i = i > 0 ? i - 1 : n - 1;
            g_i = (X[i] - x) * ex + (Y[i] - y) * ey;
            continue;
        }
        j = i + 1 < n ? i + 1 : 0;
        g_j = (X[j] - x) * ex + (Y[j] - y) * ey;
        if (g_j <= 0.0 && (closed || i < last)) {
            i = j;
            g_i = g_j;
            continue;
        }
        found = 1;
        break;
    }
    if (!found) Py_RETURN_NONE;
    j = i + 1 < n ? i + 1 : 0;
    const double denom = g_j - g_i;
    const double t = denom != 0.0 ? -g_i / denom : 0.0;
    const double ax = X[i], ay = Y[i];
    const double dx = X[j] - ax, dy = Y[j] - ay;
    const double qx = ax + t * dx, qy = ay + t * dy;
    double offset = (qy - y) * ex - (qx - x) * ey;
    const double tc = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    const double kappa = w->kappa[i] + (w->kappa[j] - w->kappa[i]) * tc;
    offset += 0.5 * kappa * (dx * dx + dy * dy) * tc * (1.0 - tc);
    PyObject *value = PyFloat_FromDouble(offset);
    if (value == NULL) return NULL;
    PyObject *index = PyLong_FromSsize_t(i);
    if (index == NULL) {
        Py_DECREF(value);
        return NULL;
    }
    PyObject *out = PyTuple_Pack(2, value, index);
    Py_DECREF(value);
    Py_DECREF(index);
    return out;
}

static PyMethodDef walker_methods[] = {
    {"project", (PyCFunction)(void (*)(void))walker_project, METH_FASTCALL,
     "project(x, y, heading, hint) -> (s, lateral_offset, heading_error, index) | None"},
    {"offset_along", (PyCFunction)(void (*)(void))walker_offset_along, METH_FASTCALL,
     "offset_along(x, y, heading, hint) -> (offset, index) | None"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject WalkerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "tracks._projection.Walker",
    .tp_basicsize = sizeof(Walker),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Walker(x, y, heading, kappa, s, closed, length): local walks on a sampled "
              "centreline.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)walker_init,
    .tp_dealloc = (destructor)walker_dealloc,
    .tp_methods = walker_methods,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_projection",
    "Compiled local walks for tracks.projection.TrackProjector.", -1, NULL,
};

PyMODINIT_FUNC PyInit__projection(void) {
    if (PyType_Ready(&WalkerType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&WalkerType);
    if (PyModule_AddObject(m, "Walker", (PyObject *)&WalkerType) < 0) {
        Py_DECREF(&WalkerType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
