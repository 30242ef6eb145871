/* The route tracker's windowed projection in C (module dualmp._routecore).
 *
 * project_window(px, py, cum, x0, x1, s_prev, back, ahead) is routing._project_py's
 * arithmetic, comparisons and order (the reference, held equal to this code bit for
 * bit by tests/test_routing.py): px, py, cum are float64 buffers of the route's
 * points and arc lengths; returns (arc length, distance) of the route point closest to
 * (x0, x1) with arc length in [s_prev - back, s_prev + ahead].  Built without
 * floating-point contraction (setup.py); hypot is libm's, which np.hypot calls.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

static Py_ssize_t bisect_right(const double *a, Py_ssize_t n, double x) {
    Py_ssize_t lo = 0, hi = n;
    while (lo < hi) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (x < a[mid]) hi = mid;
        else lo = mid + 1;
    }
    return lo;
}

static Py_ssize_t bisect_left(const double *a, Py_ssize_t n, double x) {
    Py_ssize_t lo = 0, hi = n;
    while (lo < hi) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (a[mid] < x) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

static PyObject *project_window(PyObject *self, PyObject *args) {
    PyObject *px_o, *py_o, *cum_o;
    double x0, x1, s_prev, back, ahead;
    if (!PyArg_ParseTuple(args, "OOOddddd", &px_o, &py_o, &cum_o, &x0, &x1, &s_prev, &back, &ahead)) return NULL;
    Py_buffer b[3];
    PyObject *objs[3] = {px_o, py_o, cum_o};
    int got = 0;
    PyObject *result = NULL;
    for (; got < 3; got++) {
        if (PyObject_GetBuffer(objs[got], &b[got], PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) goto done;
        if (b[got].itemsize != sizeof(double) || (b[got].format && strcmp(b[got].format, "d") != 0)
                || b[got].len != b[0].len) {
            PyErr_SetString(PyExc_ValueError, "px, py, cum: float64 buffers of one length");
            got++;
            goto done;
        }
    }
    const double *px = b[0].buf, *py = b[1].buf, *cum = b[2].buf;
    Py_ssize_t npts = b[0].len / (Py_ssize_t)sizeof(double), n = npts - 1;   /* segments */
    if (n < 1) {
        PyErr_SetString(PyExc_ValueError, "a route of fewer than two points");
        goto done;
    }
    double lo = s_prev - back, hi = s_prev + ahead;
    Py_ssize_t i0 = bisect_right(cum, npts, lo) - 1;
    i0 = (i0 > 0) ? i0 : 0;                        /* min(max(i0, 0), n - 1) */
    i0 = (i0 < n - 1) ? i0 : n - 1;
    Py_ssize_t i1 = bisect_left(cum, npts, hi) + 1;
    i1 = (i1 < n) ? i1 : n;                        /* max(min(i1, n), i0 + 1) */
    i1 = (i1 > i0 + 1) ? i1 : i0 + 1;
    Py_ssize_t m = i1 - i0;
    double *cand = PyMem_Malloc(4 * m * sizeof(double));
    if (!cand) { PyErr_NoMemory(); goto done; }
    for (Py_ssize_t k = i0; k < i1; k++) {
        double ax = px[k], ay = py[k], c0 = cum[k];
        double abx = px[k + 1] - ax, aby = py[k + 1] - ay;
        double seg = sqrt(abx * abx + aby * aby);
        seg = (seg > 1e-12) ? seg : 1e-12;
        double v = c0 + ((x0 - ax) * abx + (x1 - ay) * aby) / seg;
        double left = (c0 > lo) ? c0 : lo, right = (c0 + seg < hi) ? c0 + seg : hi;
        v = (v > left) ? v : left;
        v = (v < right) ? v : right;
        v = (v > c0) ? v : c0;
        double w = (v - c0) / seg;
        double dx = ax + w * abx - x0, dy = ay + w * aby - x1;
        double *c = cand + 4 * (k - i0);
        c[0] = dx * dx + dy * dy;
        c[1] = v;
        c[2] = dx;
        c[3] = dy;
    }
    double least = cand[0];
    for (Py_ssize_t i = 1; i < m; i++) least = (cand[4 * i] < least) ? cand[4 * i] : least;   /* Python's min */
    double near = least * (1.0 + 1e-12) + 1e-300;
    double best_s = NAN, best_d = NAN;
    for (Py_ssize_t i = 0; i < m; i++) {
        const double *c = cand + 4 * i;
        if (c[0] <= near) {
            double d = hypot(c[2], c[3]);
            if (!(d >= best_d)) {
                best_s = c[1];
                best_d = d;
            }
        }
    }
    PyMem_Free(cand);
    result = Py_BuildValue("dd", best_s, best_d);
done:
    for (int i = 0; i < got && i < 3; i++) PyBuffer_Release(&b[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"project_window", project_window, METH_VARARGS, "The windowed projection on a route (see the source)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_routecore",
                                    "The route tracker's windowed projection, compiled.", -1, methods};

PyMODINIT_FUNC PyInit__routecore(void) { return PyModule_Create(&module); }
