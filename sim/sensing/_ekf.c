/* The EKF's tick (sim/sensing/estimators.py), compiled: on 7 × 7 matrices numpy's
 * per-call overhead was most of the filter's cost (some twenty calls a tick), the
 * Jacobian's item writes and the Python of the step itself most of the rest.
 * predict(P, F, Q): P ← F·P·Fᵀ + Q; update(P, z, i, j, innovation, variance): the scalar
 * update by a measurement of z[i] (+ z[j] when j ≥ 0); single_track(z, P, F, Q, params,
 * delta, ax): the whole prediction of the single-track filter (state, Jacobian,
 * covariance); Filter(z, P, F, Q, params, noise): bound to the arrays once, its step()
 * one control tick of the filter (``SingleTrackEkf.step``: the prediction, the updates,
 * the delayed localisation's ring). The arrays are n × n and n float64, C-contiguous,
 * changed in place.
 * Every expression keeps the operations and their order of the Python it replaced
 * (compiled without contraction): the filter's estimates are bit for bit the same.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define NMAX 16

static int view(PyObject *obj, Py_buffer *b, int writable, Py_ssize_t count,
                const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, b, flags) < 0) return -1;
    if (b->itemsize != 8 || b->format == NULL || strcmp(b->format, "d") != 0 ||
        b->len != count * 8) {
        PyErr_Format(PyExc_TypeError, "%s must be a C-contiguous float64 array of %zd "
                     "values", name, count);
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

/* P ← F·P·Fᵀ + Q on n × n row-major arrays. */
static void covariance_predict(double *P, const double *F, const double *Q, Py_ssize_t n) {
    double A[NMAX * NMAX];
    for (Py_ssize_t r = 0; r < n; r++)  /* A = F·P */
        for (Py_ssize_t c = 0; c < n; c++) {
            double sum = 0.0;
            for (Py_ssize_t k = 0; k < n; k++) sum += F[r * n + k] * P[k * n + c];
            A[r * n + c] = sum;
        }
    for (Py_ssize_t r = 0; r < n; r++)  /* P = A·Fᵀ + Q */
        for (Py_ssize_t c = 0; c < n; c++) {
            double sum = 0.0;
            for (Py_ssize_t k = 0; k < n; k++) sum += A[r * n + k] * F[c * n + k];
            P[r * n + c] = sum + Q[r * n + c];
        }
}

static PyObject *predict(PyObject *self, PyObject *args) {
    PyObject *po, *fo, *qo;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "OOOn", &po, &fo, &qo, &n)) return NULL;
    if (n < 1 || n > NMAX) return PyErr_Format(PyExc_ValueError, "n must be 1..%d", NMAX);
    Py_buffer pb, fb, qb;
    if (view(po, &pb, 1, n * n, "P") < 0) return NULL;
    if (view(fo, &fb, 0, n * n, "F") < 0) { PyBuffer_Release(&pb); return NULL; }
    if (view(qo, &qb, 0, n * n, "Q") < 0) {
        PyBuffer_Release(&pb); PyBuffer_Release(&fb); return NULL;
    }
    covariance_predict(pb.buf, fb.buf, qb.buf, n);
    PyBuffer_Release(&pb); PyBuffer_Release(&fb); PyBuffer_Release(&qb);
    Py_RETURN_NONE;
}

/* The scalar update by a measurement of z[i] (+ z[j] when j ≥ 0): Ph = P·hᵀ,
 * s = h·Ph + R, gain = Ph/s; z += gain·ν, P −= gain·Phᵀ. */
static void scalar_update(double *P, double *z, Py_ssize_t n, Py_ssize_t i, Py_ssize_t j,
                          double innovation, double variance) {
    double Ph[NMAX], gain[NMAX];
    for (Py_ssize_t k = 0; k < n; k++)
        Ph[k] = j >= 0 ? P[k * n + i] + P[k * n + j] : P[k * n + i];
    double s = (j >= 0 ? Ph[i] + Ph[j] : Ph[i]) + variance;
    for (Py_ssize_t k = 0; k < n; k++) {
        gain[k] = Ph[k] / s;
        z[k] += gain[k] * innovation;
    }
    for (Py_ssize_t r = 0; r < n; r++)
        for (Py_ssize_t c = 0; c < n; c++) P[r * n + c] -= gain[r] * Ph[c];
}

static PyObject *update(PyObject *self, PyObject *args) {
    PyObject *po, *zo;
    Py_ssize_t i, j;
    double innovation, variance;
    if (!PyArg_ParseTuple(args, "OOnndd", &po, &zo, &i, &j, &innovation, &variance))
        return NULL;
    Py_buffer zb, pb;
    if (PyObject_GetBuffer(zo, &zb, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0)
        return NULL;
    Py_ssize_t n = zb.len / 8;
    if (zb.itemsize != 8 || n < 1 || n > NMAX || i < 0 || i >= n || j >= n) {
        PyBuffer_Release(&zb);
        return PyErr_Format(PyExc_ValueError, "z must hold 1..%d float64, i and j index it",
                            NMAX);
    }
    if (view(po, &pb, 1, n * n, "P") < 0) { PyBuffer_Release(&zb); return NULL; }
    scalar_update(pb.buf, zb.buf, n, i, j, innovation, variance);
    PyBuffer_Release(&pb); PyBuffer_Release(&zb);
    Py_RETURN_NONE;
}

/* Python's float remainder (the sign of the divisor), then the shift: (a + π) % 2π − π. */
static double wrap(double angle) {
    const double two_pi = 2.0 * M_PI;
    double mod = fmod(angle + M_PI, two_pi);
    if (mod) {
        if ((two_pi < 0) != (mod < 0)) mod += two_pi;
    } else {
        mod = copysign(0.0, two_pi);
    }
    return mod - M_PI;
}

/* The parameters' order in single_track's params (float64). */
enum { T_, MASS, IZ, LF, LR, CF, CR, MIN_SPEED, VY_DYNAMICS, NPARAMS };
#define N_STATE 7

/* The single-track model's prediction of z (Euler), its Jacobian F and P ← F·P·Fᵀ + Q. */
static void predict_single_track(double *z, double *P, double *F, const double *Q,
                                 const double *par, double delta, double ax) {
    const Py_ssize_t n = N_STATE;
    const double T = par[T_], m = par[MASS], Iz = par[IZ], lf = par[LF], lr = par[LR];
    const double Cf = par[CF], Cr = par[CR], min_speed = par[MIN_SPEED];
    const int vy_dynamics = par[VY_DYNAMICS] != 0.0;
    const double vx = z[0], vy = z[1], r = z[2], X = z[3], Y = z[4], psi = z[5], b = z[6];
    /* the linear tyres' forces and the single-track model's derivatives */
    const double u = vx > min_speed ? vx : min_speed;
    const double cos_d = cos(delta);
    const double alpha_f = delta - (vy + lf * r) / u;
    const double alpha_r = -(vy - lr * r) / u;
    const double Fyf = Cf * alpha_f, Fyr = Cr * alpha_r;
    const double c = cos(psi), s = sin(psi);
    const double vy_dot = vy_dynamics ? (Fyf * cos_d + Fyr) / m - r * vx : 0.0;
    const double r_dot = (lf * Fyf * cos_d - lr * Fyr) / Iz;
    /* derivatives of the tyre forces by vx (only above the minimum speed), vy and r */
    const double fast = vx > min_speed ? 1.0 : 0.0;
    const double dFf_dvx = fast * Cf * (vy + lf * r) / (u * u);
    const double dFr_dvx = fast * Cr * (vy - lr * r) / (u * u);
    const double dFf_dvy = -Cf / u, dFr_dvy = -Cr / u;
    const double dFf_dr = -Cf * lf / u, dFr_dr = Cr * lr / u;
    /* the Jacobian: its other entries keep their identity values */
    F[0 * n + 1] = r * T;
    F[0 * n + 2] = vy * T;
    if (vy_dynamics) {
        F[1 * n + 0] = ((dFf_dvx * cos_d + dFr_dvx) / m - r) * T;
        F[1 * n + 1] = 1.0 + (dFf_dvy * cos_d + dFr_dvy) / m * T;
        F[1 * n + 2] = ((dFf_dr * cos_d + dFr_dr) / m - vx) * T;
    }
    F[2 * n + 0] = (lf * dFf_dvx * cos_d - lr * dFr_dvx) / Iz * T;
    F[2 * n + 1] = (lf * dFf_dvy * cos_d - lr * dFr_dvy) / Iz * T;
    F[2 * n + 2] = 1.0 + (lf * dFf_dr * cos_d - lr * dFr_dr) / Iz * T;
    F[3 * n + 0] = c * T;
    F[3 * n + 1] = -s * T;
    F[3 * n + 5] = (-vx * s - vy * c) * T;
    F[4 * n + 0] = s * T;
    F[4 * n + 1] = c * T;
    F[4 * n + 5] = (vx * c - vy * s) * T;
    F[5 * n + 2] = T;
    /* Euler over the period */
    z[0] = vx + (ax + r * vy) * T;
    z[1] = vy + vy_dot * T;
    z[2] = r + r_dot * T;
    z[3] = X + (vx * c - vy * s) * T;
    z[4] = Y + (vx * s + vy * c) * T;
    z[5] = wrap(psi + r * T);
    z[6] = b;
    covariance_predict(P, F, Q, n);
}

/* The arguments both entry points share: z, P, F, Q, params as buffers. */
typedef struct { Py_buffer z, P, F, Q, par; } Views;

static int open_views(Views *v, PyObject *zo, PyObject *po, PyObject *fo, PyObject *qo,
                      PyObject *paro) {
    const Py_ssize_t n = N_STATE;
    if (view(zo, &v->z, 1, n, "z") < 0) return -1;
    if (view(po, &v->P, 1, n * n, "P") < 0) goto release_z;
    if (view(fo, &v->F, 1, n * n, "F") < 0) goto release_p;
    if (view(qo, &v->Q, 0, n * n, "Q") < 0) goto release_f;
    if (view(paro, &v->par, 0, NPARAMS, "params") < 0) goto release_q;
    return 0;
release_q:
    PyBuffer_Release(&v->Q);
release_f:
    PyBuffer_Release(&v->F);
release_p:
    PyBuffer_Release(&v->P);
release_z:
    PyBuffer_Release(&v->z);
    return -1;
}

static void close_views(Views *v) {
    PyBuffer_Release(&v->par); PyBuffer_Release(&v->Q); PyBuffer_Release(&v->F);
    PyBuffer_Release(&v->P); PyBuffer_Release(&v->z);
}

static PyObject *single_track(PyObject *self, PyObject *args) {
    PyObject *zo, *po, *fo, *qo, *paro;
    double delta, ax;
    if (!PyArg_ParseTuple(args, "OOOOOdd", &zo, &po, &fo, &qo, &paro, &delta, &ax))
        return NULL;
    Views v;
    if (open_views(&v, zo, po, fo, qo, paro) < 0) return NULL;
    double *z = v.z.buf;
    predict_single_track(z, v.P.buf, v.F.buf, v.Q.buf, v.par.buf, delta, ax);
    PyObject *pose = Py_BuildValue("(ddd)", z[3], z[4], z[5]);
    close_views(&v);
    return pose;
}

/* The measurement noise and the wheel radius, in ``noise``'s order. */
enum { WHEEL_RADIUS, R_GYRO, R_WHEELS, R_POSITION, R_HEADING, NNOISE };

/* A filter bound to its arrays (z, P, F, Q, params) once: a tick's call then takes no
 * buffers, which cost more than the arithmetic on these small arrays. The ring holds the
 * predicted poses (X, Y, ψ) of the last ticks, oldest first, for the delayed
 * localisation's innovations. */
typedef struct {
    PyObject_HEAD
    Views v;
    int open;
    double noise[NNOISE];
    double *ring;
    Py_ssize_t start, count, cap;
    long long ticks;
} Filter;

static int Filter_init(Filter *self, PyObject *args, PyObject *kwds) {
    PyObject *zo, *po, *fo, *qo, *paro;
    double *k = self->noise;
    if (!PyArg_ParseTuple(args, "OOOOO(ddddd)", &zo, &po, &fo, &qo, &paro, &k[0], &k[1],
                          &k[2], &k[3], &k[4]))
        return -1;
    if (self->open) { close_views(&self->v); self->open = 0; }
    if (open_views(&self->v, zo, po, fo, qo, paro) < 0) return -1;
    self->open = 1;
    self->start = self->count = 0;
    self->ticks = 0;
    return 0;
}

static void Filter_dealloc(Filter *self) {
    if (self->open) close_views(&self->v);
    PyMem_Free(self->ring);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* The ring's i-th pose from the oldest. */
static double *ring_at(Filter *f, Py_ssize_t i) {
    return f->ring + 3 * ((f->start + i) % f->cap);
}

static int ring_append(Filter *f, const double *pose) {
    if (f->count == f->cap) {  /* full: double it, oldest first again */
        Py_ssize_t cap = f->cap ? 2 * f->cap : 64;
        double *ring = PyMem_Malloc(sizeof(double) * 3 * cap);
        if (ring == NULL) { PyErr_NoMemory(); return -1; }
        for (Py_ssize_t i = 0; i < f->count; i++) memcpy(ring + 3 * i, ring_at(f, i), 24);
        PyMem_Free(f->ring);
        f->ring = ring;
        f->cap = cap;
        f->start = 0;
    }
    memcpy(f->ring + 3 * ((f->start + f->count) % f->cap), pose, 24);
    f->count++;
    return 0;
}

/* The readings' fields a step reads, by name. */
enum { R_WHEELS_NEW, R_WHEEL_SPEEDS, R_STEERING, R_AX, R_IMU_NEW, R_YAW_RATE,
       R_POSITION_NEW, R_POSITION_AGE, R_X, R_Y, R_YAW, NREAD };
static const char *READ_TEXT[NREAD] = {
    "wheels_new", "wheel_speeds", "steering", "ax", "imu_new", "yaw_rate", "position_new",
    "position_age", "x", "y", "yaw"};
static PyObject *read_names[NREAD];

static int read_double(PyObject *r, int field, double *out) {
    PyObject *value = PyObject_GetAttr(r, read_names[field]);
    if (value == NULL) return -1;
    *out = PyFloat_AsDouble(value);
    Py_DECREF(value);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int read_flag(PyObject *r, int field, int *out) {
    PyObject *value = PyObject_GetAttr(r, read_names[field]);
    if (value == NULL) return -1;
    *out = PyObject_IsTrue(value);
    Py_DECREF(value);
    return *out < 0 ? -1 : 0;
}

/* step(readings) -> (vx, vy, r, X, Y, ψ): one control tick of the filter
 * (``SingleTrackEkf.step``): the prediction, the gyro's update (r + b) where a sample
 * arrived, the wheel speeds' mean's (vx) where theirs did, and where a localisation
 * sample arrived its three updates, each innovation taken against the predicted pose of
 * the tick it was sampled at (``position_age`` old, from the ring), then ψ wrapped and
 * the ring cut to what the next sample can reach back to; every 64 ticks P is made
 * symmetric again, (P + Pᵀ)·½ (rounding makes it drift, slowly). */
static PyObject *Filter_step(Filter *self, PyObject *r) {
    if (!self->open) return PyErr_Format(PyExc_ValueError, "the filter has no arrays");
    int wheels_new, imu_new, position_new;
    double steering, ax, gyro, vx_wheels = 0.0;
    if (read_flag(r, R_WHEELS_NEW, &wheels_new) < 0 || read_flag(r, R_IMU_NEW, &imu_new) < 0
        || read_flag(r, R_POSITION_NEW, &position_new) < 0 ||
        read_double(r, R_STEERING, &steering) < 0 || read_double(r, R_AX, &ax) < 0 ||
        read_double(r, R_YAW_RATE, &gyro) < 0)
        return NULL;
    const double *k = self->noise;
    if (wheels_new) {
        PyObject *w = PyObject_GetAttr(r, read_names[R_WHEEL_SPEEDS]);
        if (w == NULL) return NULL;
        PyObject *seq = PySequence_Fast(w, "wheel_speeds must be a sequence of 4");
        Py_DECREF(w);
        if (seq == NULL) return NULL;
        if (PySequence_Fast_GET_SIZE(seq) != 4) {
            Py_DECREF(seq);
            return PyErr_Format(PyExc_ValueError, "wheel_speeds must hold 4 values");
        }
        double sum = 0.0;
        for (int i = 0; i < 4; i++) {
            double v = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
            if (v == -1.0 && PyErr_Occurred()) { Py_DECREF(seq); return NULL; }
            sum = i == 0 ? v : sum + v;
        }
        Py_DECREF(seq);
        vx_wheels = sum * 0.25 * k[WHEEL_RADIUS];
    }
    double age = 0.0, x = 0.0, y = 0.0, yaw = 0.0;  /* read first: a bad one changes nothing */
    if (position_new) {
        if (read_double(r, R_POSITION_AGE, &age) < 0 || read_double(r, R_X, &x) < 0 ||
            read_double(r, R_Y, &y) < 0 || read_double(r, R_YAW, &yaw) < 0)
            return NULL;
        if (!(isfinite(age) && age >= 0.0)) {
            PyErr_SetString(PyExc_ValueError, "position_age must be finite and >= 0 s");
            return NULL;
        }
    }
    double *z = self->v.z.buf, *P = self->v.P.buf;
    predict_single_track(z, P, self->v.F.buf, self->v.Q.buf, self->v.par.buf, steering, ax);
    if (ring_append(self, z + 3) < 0) return NULL;
    if (imu_new) scalar_update(P, z, N_STATE, 2, 6, gyro - (z[2] + z[6]), k[R_GYRO]);
    if (wheels_new) scalar_update(P, z, N_STATE, 0, -1, vx_wheels - z[0], k[R_WHEELS]);
    if (position_new) {
        /* The tick the sample was taken at: ``age`` in whole ticks (rounded half to
         * even, as Python's round), the oldest pose where the ring is shorter. Counted
         * in double: a huge age must not overflow the index. */
        double lag = nearbyint(age / ((const double *)self->v.par.buf)[T_]);
        const double *past = ring_at(
            self, lag < (double)self->count ? self->count - 1 - (Py_ssize_t)lag : 0);
        double px = past[0], py = past[1], ppsi = past[2];
        scalar_update(P, z, N_STATE, 3, -1, x - px, k[R_POSITION]);
        scalar_update(P, z, N_STATE, 4, -1, y - py, k[R_POSITION]);
        scalar_update(P, z, N_STATE, 5, -1, wrap(yaw - ppsi), k[R_HEADING]);
        z[5] = wrap(z[5]);
        if ((double)self->count > 2.0 * lag + 2.0) {  /* keep the last 2·lag + 2 */
            Py_ssize_t keep = 2 * (Py_ssize_t)lag + 2;
            self->start = (self->start + self->count - keep) % self->cap;
            self->count = keep;
        }
    }
    if (++self->ticks % 64 == 0) {
        const Py_ssize_t n = N_STATE;
        for (Py_ssize_t i = 0; i < n; i++)
            for (Py_ssize_t j = i; j < n; j++) {
                double sym = (P[i * n + j] + P[j * n + i]) * 0.5;
                P[i * n + j] = P[j * n + i] = sym;
            }
    }
    return Py_BuildValue("(dddddd)", z[0], z[1], z[2], z[3], z[4], z[5]);
}

/* ring() -> (ticks, [(X, Y, ψ), ...]) and load_ring(ticks, poses): the step's own state,
 * for a copy of the filter. */
static PyObject *Filter_ring(Filter *self, PyObject *unused) {
    PyObject *poses = PyList_New(self->count);
    if (poses == NULL) return NULL;
    for (Py_ssize_t i = 0; i < self->count; i++) {
        const double *p = ring_at(self, i);
        PyObject *pose = Py_BuildValue("(ddd)", p[0], p[1], p[2]);
        if (pose == NULL) { Py_DECREF(poses); return NULL; }
        PyList_SET_ITEM(poses, i, pose);
    }
    return Py_BuildValue("(LN)", self->ticks, poses);
}

static PyObject *Filter_load_ring(Filter *self, PyObject *args) {
    long long ticks;
    PyObject *poses;
    if (!PyArg_ParseTuple(args, "LO", &ticks, &poses)) return NULL;
    PyObject *seq = PySequence_Fast(poses, "poses must be a sequence");
    if (seq == NULL) return NULL;
    self->start = self->count = 0;
    for (Py_ssize_t i = 0; i < PySequence_Fast_GET_SIZE(seq); i++) {
        PyObject *item = PySequence_Fast(PySequence_Fast_GET_ITEM(seq, i),
                                         "each pose must be a sequence (X, Y, psi)");
        if (item == NULL) { Py_DECREF(seq); return NULL; }
        double pose[3];
        int ok = PySequence_Fast_GET_SIZE(item) == 3;
        if (!ok) PyErr_SetString(PyExc_ValueError, "each pose must hold 3 values (X, Y, psi)");
        for (int k = 0; ok && k < 3; k++) {
            pose[k] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(item, k));
            ok = !(pose[k] == -1.0 && PyErr_Occurred());
        }
        Py_DECREF(item);
        if (!ok || ring_append(self, pose) < 0) {
            Py_DECREF(seq);
            self->start = self->count = 0;
            return NULL;
        }
    }
    Py_DECREF(seq);
    self->ticks = ticks;
    Py_RETURN_NONE;
}

static PyMethodDef Filter_methods[] = {
    {"step", (PyCFunction)Filter_step, METH_O,
     "step(readings) -> (vx, vy, r, X, Y, psi): one control tick of the filter"},
    {"ring", (PyCFunction)Filter_ring, METH_NOARGS,
     "ring() -> (ticks, poses): the step's state (its tick count and ring of poses)"},
    {"load_ring", (PyCFunction)Filter_load_ring, METH_VARARGS,
     "load_ring(ticks, poses): restore what ring() returned"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject FilterType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "sim.sensing._ekf.Filter",
    .tp_doc = "Filter(z, P, F, Q, params, noise): the single-track EKF's arithmetic on these arrays "
              "(7, 7x7, 7x7, 7x7 and 9 float64, changed in place)",
    .tp_basicsize = sizeof(Filter),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Filter_init,
    .tp_dealloc = (destructor)Filter_dealloc,
    .tp_methods = Filter_methods,
};

static PyMethodDef methods[] = {
    {"single_track", single_track, METH_VARARGS,
     "single_track(z, P, F, Q, params, delta, ax) -> (X, Y, psi): the single-track EKF's "
     "prediction in place (state, Jacobian F, covariance); params = (T, m, Iz, lf, lr, Cf, "
     "Cr, min_speed, vy_dynamics)"},
    {"predict", predict, METH_VARARGS, "predict(P, F, Q, n): P ← F·P·Fᵀ + Q in place"},
    {"update", update, METH_VARARGS,
     "update(P, z, i, j, innovation, variance): a scalar Kalman update in place"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ekf",
                                    "The EKF's covariance arithmetic, compiled.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__ekf(void) {
    for (int i = 0; i < NREAD; i++)
        if ((read_names[i] = PyUnicode_InternFromString(READ_TEXT[i])) == NULL) return NULL;
    if (PyType_Ready(&FilterType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&FilterType);
    if (PyModule_AddObject(m, "Filter", (PyObject *)&FilterType) < 0) {
        Py_DECREF(&FilterType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
