/* EMRAC's tick (emrac/adaptive.py, ``Emrac._step_python``), compiled.
 *
 * In the closed loop the Python tick cost 20–50 µs, 4–5 times its cost when run hot: the
 * physics steps between ticks evict the caches, and a Python tick touches far more code
 * and objects than its arithmetic needs. This is the same tick on plain C doubles.
 *
 * Tick(rows, n, constants): ``rows`` the speed lattice (float64, C-contiguous, one row
 * per lattice speed: K0[n], KR0, Ce[n], Φ[n·n] row-major, Γ[n], the ΔK bounds[n], the
 * ΔKR bound, the rates' normalisation), ``constants`` the floats of ``CONSTANTS`` below
 * in that order. ``step(vx, vy, yaw_rate, steering, kappa)`` runs one tick and returns
 * the command; ``row`` is the tick's record row (a list, ``_record_shapes`` order). The
 * state is read through the getters, saved by ``state()`` and restored by ``load()``.
 *
 * Every expression keeps the operations and their order of the Python it replaces
 * (compiled without contraction), so the commands are bit for bit the Python tick's;
 * tests/test_emrac.py drives both side by side.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#define NMAX 8

enum {  /* the constants' order (adaptive.py's ``_law_constants``) */
    C_V0, C_INV_STEP, C_PERIOD, C_LEAK, C_RATE, C_SWITCH_LEAK, C_SWITCH_RATE, C_BETA,
    C_LIMIT, C_MAX_STEP, C_FREEZE_SPEED, C_KN_MAX, C_WIDTH, C_ADAPT, C_WEIGHTED, C_CF_M,
    C_CR_M, C_SHARE_DECAY, C_CEILING, C_LF, C_LR, C_MIN_ACCEL, C_SHARE_LOW, C_SHARE_HIGH,
    C_FALLOFF, C_MEASURED_STEERING, C_DECAY, C_COUNT
};

/* The mutable state, in ``state()``'s order. */
typedef struct {
    double x[NMAX], xm[NMAX], K[NMAX], dk[NMAX];
    double eta, dpsi, kappa_prev;            /* PathStates */
    double dkr, kr, kn, phi, ye, u, kappa;   /* ΔKR, KR, KN, φN, ye, u, κref */
    double vy_prev, ay_mean, ay_lin_mean, linear_share, linear_weight, switching_weight;
    double started, saturated, has_vy_prev;  /* 0 or 1 */
} State;

typedef struct {
    PyObject_HEAD
    Py_buffer rows;
    int have_rows;
    Py_ssize_t n, width, last;
    double c[C_COUNT];
    State s;
    PyObject *row;  /* the last tick's record row */
} Tick;

static void reset_state(Tick *t) {
    memset(&t->s, 0, sizeof(State));
    t->s.linear_share = t->s.linear_weight = t->s.switching_weight = 1.0;
}

static int Tick_init(Tick *self, PyObject *args, PyObject *kwds) {
    PyObject *rows, *constants;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "OnO", &rows, &n, &constants)) return -1;
    if (n < 1 || n > NMAX) {
        PyErr_Format(PyExc_ValueError, "n must be 1..%d", NMAX);
        return -1;
    }
    /* Everything is read and checked before the tick changes: a failed __init__ leaves
     * a working tick as it was. */
    double c[C_COUNT];
    PyObject *seq = PySequence_Fast(constants, "constants must be a sequence");
    if (seq == NULL) return -1;
    if (PySequence_Fast_GET_SIZE(seq) != C_COUNT) {
        Py_DECREF(seq);
        PyErr_Format(PyExc_ValueError, "%d constants expected", C_COUNT);
        return -1;
    }
    for (Py_ssize_t i = 0; i < C_COUNT; i++) {
        c[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
        if (c[i] == -1.0 && PyErr_Occurred()) { Py_DECREF(seq); return -1; }
    }
    Py_DECREF(seq);
    Py_buffer view;
    if (PyObject_GetBuffer(rows, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    Py_ssize_t width = n + 1 + n + n * n + n + n + 1 + 1;
    if (view.itemsize != 8 || view.format == NULL || strcmp(view.format, "d") != 0 ||
        view.len == 0 || view.len % (8 * width) != 0) {
        PyBuffer_Release(&view);
        PyErr_Format(PyExc_TypeError, "rows must be C-contiguous float64 rows of %zd",
                     width);
        return -1;
    }
    if (self->have_rows) PyBuffer_Release(&self->rows);
    self->rows = view;
    self->have_rows = 1;
    self->n = n;
    self->width = width;
    self->last = view.len / (8 * width) - 1;
    memcpy(self->c, c, sizeof(c));
    reset_state(self);
    Py_CLEAR(self->row);
    return 0;
}

/* A Tick made by __new__ alone has no lattice: its methods refuse rather than read
 * nothing. */
static int ready(Tick *self) {
    if (self->have_rows) return 1;
    PyErr_SetString(PyExc_ValueError, "the tick has no lattice (Tick.__init__ not run)");
    return 0;
}

static void Tick_dealloc(Tick *self) {
    if (self->have_rows) PyBuffer_Release(&self->rows);
    Py_XDECREF(self->row);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* ``Emrac._linear_weight``: w from ρ = ⟨ay⟩/⟨ay,lin⟩ (and wN beside it); −1 with
 * ZeroDivisionError set where the Python divides by ⟨ay,lin⟩ = 0 (a zero
 * ``linear_share_min_accel``). */
static double linear_weight(Tick *t, double vx, double vy, double r, double steering) {
    State *s = &t->s;
    const double *c = t->c;
    int had = s->has_vy_prev != 0.0;
    double previous = s->vy_prev;
    s->vy_prev = vy;
    s->has_vy_prev = 1.0;
    if (!had || vx < 1.0) return s->linear_weight;
    double ay = (vy - previous) / c[C_PERIOD] + vx * r;
    double ay_lin = c[C_CF_M] * (steering - (vy + c[C_LF] * r) / vx) +
                    c[C_CR_M] * (c[C_LR] * r - vy) / vx;
    double a = c[C_SHARE_DECAY];
    s->ay_mean = a * s->ay_mean + (1.0 - a) * ay;
    double lin = s->ay_lin_mean = a * s->ay_lin_mean + (1.0 - a) * ay_lin;
    if (fabs(lin) < c[C_MIN_ACCEL]) return s->linear_weight;
    if (lin == 0.0) {
        PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
        return -1.0;
    }
    double rho = s->linear_share = s->ay_mean / lin;
    double w = (rho - c[C_SHARE_LOW]) / (c[C_SHARE_HIGH] - c[C_SHARE_LOW]);
    w = w < 0.0 ? 0.0 : (w > 1.0 ? 1.0 : w);
    s->linear_weight = w;
    double wn = w;
    if (c[C_CEILING] > 0 && rho > c[C_FALLOFF]) {
        double wu = (c[C_CEILING] - rho) / (c[C_CEILING] - c[C_FALLOFF]);
        wn = wu < 0.0 ? 0.0 : (wu < w ? wu : w);
    }
    s->switching_weight = wn;
    return w;
}

static inline double clamp(double v, double b) { return v > b ? b : (v < -b ? -b : v); }

static PyObject *Tick_step(Tick *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 5) {
        PyErr_SetString(PyExc_TypeError, "step(vx, vy, yaw_rate, steering, kappa)");
        return NULL;
    }
    double in[5];
    for (int i = 0; i < 5; i++) {
        in[i] = PyFloat_AsDouble(args[i]);
        if (in[i] == -1.0 && PyErr_Occurred()) return NULL;
    }
    double vx = in[0], vy = in[1], r = in[2], steering = in[3], kappa = in[4];
    if (!ready(self)) return NULL;
    State *s = &self->s;
    const double *c = self->c;
    Py_ssize_t n = self->n;
    /* The lattice row nearest vx (``_lattice_index``; its int() refuses +inf). */
    double f = (vx - c[C_V0]) * c[C_INV_STEP] + 0.5;
    if (isinf(f) && f > 0.0) {
        PyErr_SetString(PyExc_OverflowError, "cannot convert float infinity to integer");
        return NULL;
    }
    Py_ssize_t i = 0;
    if (f > 0.0) i = f >= (double)self->last ? self->last : (Py_ssize_t)f;
    const double *row = (const double *)self->rows.buf + i * self->width;
    const double *K0 = row, *Ce = row + n + 1, *Phi = Ce + n, *Gamma = Phi + n * n;
    const double *bound = Gamma + n;
    double KR0 = row[n], kr_bound = bound[n], norm = bound[n + 1];
    /* 1. The path states (``PathStates.update``). */
    int first = !s->started;
    double *x = s->x;
    if (s->started) {
        s->eta += c[C_PERIOD] * (x[0] + vx * s->dpsi);
        s->dpsi += c[C_PERIOD] * (x[1] - vx * s->kappa_prev);
    }
    double delta = 0.0;
    if (n == 5) {
        if (c[C_MEASURED_STEERING] != 0.0) delta = steering;
        else if (s->started) delta = c[C_DECAY] * x[4] + (1.0 - c[C_DECAY]) * s->u;
    }
    x[0] = vy; x[1] = r; x[2] = s->eta; x[3] = s->dpsi;
    if (n == 5) x[4] = delta;
    s->started = 1.0;
    s->kappa_prev = kappa;
    if (first) memcpy(s->xm, x, sizeof(double) * n);
    double *xm = s->xm, xe[NMAX];
    /* 2.–3. Model-following error and adaptation. */
    double ye = 0.0;
    for (Py_ssize_t k = 0; k < n; k++) xe[k] = xm[k] - x[k];
    for (Py_ssize_t k = 0; k < n; k++) ye += Ce[k] * xe[k];
    double w = c[C_WEIGHTED] != 0.0 ? linear_weight(self, vx, vy, r, steering) : 1.0;
    if (w < 0.0) return NULL;
    double wye = w * ye * norm;
    double wn = s->switching_weight;
    double wnye = wn == w ? wye : wn * ye * norm;
    double *dk = s->dk;
    if (c[C_ADAPT] != 0.0 && vx >= c[C_FREEZE_SPEED] && !s->saturated) {
        double leak = c[C_LEAK], cc = c[C_RATE] * wye;
        for (Py_ssize_t k = 0; k < n; k++) dk[k] = clamp(dk[k] * leak + cc * x[k], bound[k]);
        s->dkr = clamp(s->dkr * leak + cc * kappa, kr_bound);
        double kn = s->kn * c[C_SWITCH_LEAK] + c[C_SWITCH_RATE] * fabs(wnye);
        s->kn = kn < 0.0 ? 0.0 : (kn > c[C_KN_MAX] ? c[C_KN_MAX] : kn);
    } else {
        for (Py_ssize_t k = 0; k < n; k++) dk[k] = clamp(dk[k], bound[k]);
        s->dkr = clamp(s->dkr, kr_bound);
    }
    double by = c[C_BETA] * wye;
    for (Py_ssize_t k = 0; k < n; k++) s->K[k] = K0[k] + dk[k] + by * x[k];
    double KR = KR0 + s->dkr + by * kappa;
    double phi = s->kn * ye / (fabs(ye) + c[C_WIDTH]);
    /* 4. Output with amplitude and rate saturation (``saturate_steering``). */
    double u = 0.0;
    for (Py_ssize_t k = 0; k < n; k++) u += s->K[k] * x[k];
    u = u + KR * kappa + phi;
    double lo = s->u - c[C_MAX_STEP], hi = s->u + c[C_MAX_STEP];
    if (lo < -c[C_LIMIT]) lo = -c[C_LIMIT];
    if (hi > c[C_LIMIT]) hi = c[C_LIMIT];
    s->saturated = 1.0;
    if (u < lo) u = lo;
    else if (u > hi) u = hi;
    else s->saturated = 0.0;
    /* The record row, with xm as used this tick. */
    PyObject *out = PyList_New(5 * n + 8);
    if (out == NULL) return NULL;
    Py_ssize_t j = 0;
#define PUT(value) do { \
        PyObject *item_ = PyFloat_FromDouble(value); \
        if (item_ == NULL) { Py_DECREF(out); return NULL; } \
        PyList_SET_ITEM(out, j++, item_); \
    } while (0)
    for (Py_ssize_t k = 0; k < n; k++) PUT(x[k]);
    for (Py_ssize_t k = 0; k < n; k++) PUT(xm[k]);
    for (Py_ssize_t k = 0; k < n; k++) PUT(xe[k]);
    PUT(ye);
    for (Py_ssize_t k = 0; k < n; k++) PUT(s->K[k]);
    PUT(KR); PUT(s->kn); PUT(phi); PUT(u);
    for (Py_ssize_t k = 0; k < n; k++) PUT(dk[k]);
    PUT(s->dkr); PUT(s->linear_share); PUT(w);
#undef PUT
    Py_XSETREF(self->row, out);
    /* 5. Reference model, exact over the next period: xm ← Φ xm + Γ κref. The Python's
     * five-state product starts from its first term, its generic one from 0.0: they
     * differ in the sign of a zero sum, which the record shows. */
    double next[NMAX];
    for (Py_ssize_t a = 0; a < n; a++) {
        double sum = n == 5 ? Phi[a * n] * xm[0] : 0.0;
        for (Py_ssize_t b = n == 5 ? 1 : 0; b < n; b++) sum += Phi[a * n + b] * xm[b];
        next[a] = sum + Gamma[a] * kappa;
    }
    memcpy(xm, next, sizeof(double) * n);
    s->ye = ye; s->kr = KR; s->phi = phi; s->u = u; s->kappa = kappa;
    return PyFloat_FromDouble(u);
}

static PyObject *Tick_reset(Tick *self, PyObject *unused) {
    reset_state(self);
    Py_CLEAR(self->row);
    Py_RETURN_NONE;
}

static PyObject *list_of(const double *v, Py_ssize_t n) {
    PyObject *out = PyList_New(n);
    if (out == NULL) return NULL;
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *item = PyFloat_FromDouble(v[k]);
        if (item == NULL) { Py_DECREF(out); return NULL; }
        PyList_SET_ITEM(out, k, item);
    }
    return out;
}

#define STATE_SIZE (sizeof(State) / sizeof(double))

static PyObject *Tick_state(Tick *self, PyObject *unused) {
    if (!ready(self)) return NULL;
    return list_of((const double *)&self->s, STATE_SIZE);
}

static PyObject *Tick_load(Tick *self, PyObject *state) {
    if (!ready(self)) return NULL;
    PyObject *seq = PySequence_Fast(state, "state must be a sequence");
    if (seq == NULL) return NULL;
    if ((size_t)PySequence_Fast_GET_SIZE(seq) != STATE_SIZE) {
        Py_DECREF(seq);
        return PyErr_Format(PyExc_ValueError, "a state of %zu values expected", STATE_SIZE);
    }
    State loaded;  /* all or nothing: a bad item leaves the state as it was */
    double *v = (double *)&loaded;
    for (size_t k = 0; k < STATE_SIZE; k++) {
        v[k] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, k));
        if (v[k] == -1.0 && PyErr_Occurred()) { Py_DECREF(seq); return NULL; }
    }
    Py_DECREF(seq);
    self->s = loaded;
    Py_RETURN_NONE;
}

static PyObject *get_row(Tick *self, void *unused) {
    if (self->row == NULL) Py_RETURN_NONE;
    Py_INCREF(self->row);
    return self->row;
}

#define VECTOR_GETTER(name) \
    static PyObject *get_##name(Tick *self, void *unused) { \
        return list_of(self->s.name, self->n); \
    }
VECTOR_GETTER(x)
VECTOR_GETTER(xm)
VECTOR_GETTER(K)
VECTOR_GETTER(dk)

static PyObject *get_scalar(Tick *self, void *offset) {
    return PyFloat_FromDouble(*(double *)((char *)&self->s + (size_t)offset));
}

static PyObject *get_saturated(Tick *self, void *unused) {
    return PyBool_FromLong(self->s.saturated != 0.0);
}

#define SCALAR(pyname, field, doc) \
    {pyname, (getter)get_scalar, NULL, doc, (void *)offsetof(State, field)}

static PyGetSetDef Tick_getset[] = {
    {"row", (getter)get_row, NULL, "the last tick's record row", NULL},
    {"x", (getter)get_x, NULL, "x as used at the last tick", NULL},
    {"xm", (getter)get_xm, NULL, "the reference model's state for the next tick", NULL},
    {"K", (getter)get_K, NULL, "the state gains K", NULL},
    {"delta_gain", (getter)get_dk, NULL, "ΔK = KI − K0(vx)", NULL},
    {"saturated", (getter)get_saturated, NULL, "whether the last command was clamped", NULL},
    SCALAR("ye", ye, "ye"),
    SCALAR("u", u, "the last command"),
    SCALAR("delta_reference_gain", dkr, "ΔKR"),
    SCALAR("reference_gain", kr, "KR"),
    SCALAR("switching_gain", kn, "KN"),
    SCALAR("switching", phi, "φN"),
    SCALAR("reference_curvature", kappa, "κref"),
    SCALAR("linear_share", linear_share, "ρ"),
    SCALAR("linear_weight", linear_weight, "w"),
    SCALAR("switching_weight", switching_weight, "wN"),
    {NULL}
};

static PyMethodDef Tick_methods[] = {
    {"step", (PyCFunction)(void (*)(void))Tick_step, METH_FASTCALL,
     "step(vx, vy, yaw_rate, steering, kappa) -> the command (rad)"},
    {"reset", (PyCFunction)Tick_reset, METH_NOARGS, "back to the state before a run"},
    {"state", (PyCFunction)Tick_state, METH_NOARGS, "the mutable state, as a list"},
    {"load", (PyCFunction)Tick_load, METH_O, "restore a state() list"},
    {NULL}
};

static PyTypeObject TickType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "emrac._law.Tick",
    .tp_doc = "Tick(rows, n, constants): EMRAC's tick on the speed lattice ``rows``",
    .tp_basicsize = sizeof(Tick),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Tick_init,
    .tp_dealloc = (destructor)Tick_dealloc,
    .tp_methods = Tick_methods,
    .tp_getset = Tick_getset,
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_law",
                                    "EMRAC's tick, compiled (emrac/adaptive.py).", -1, NULL};

PyMODINIT_FUNC PyInit__law(void) {
    if (PyType_Ready(&TickType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&TickType);
    if (PyModule_AddObject(m, "Tick", (PyObject *)&TickType) < 0) {
        Py_DECREF(&TickType);
        Py_DECREF(m);
        return NULL;
    }
    PyModule_AddIntConstant(m, "CONSTANTS", C_COUNT);
    return m;
}
