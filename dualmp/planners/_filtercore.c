/* The S1 safety filter's hot loops in C (module dualmp.planners._filtercore).
 *
 * The operations, comparisons and order of the Python they replace, at a fraction of
 * the interpreter's cost: search_batch is SafetyFilter._search_py's candidate tests
 * (the reference, which tests/test_neural.py holds this code equal to, bit for bit),
 * step_check the rollout loop's test of the held proposal's step, point_dist_list
 * SafetyFilter.point_dist's row.  Built without floating-point contraction (setup.py:
 * -ffp-contract=off), so every product and sum rounds as Python's; sqrt and fabs are
 * exact in IEEE arithmetic, and Python's max/min are written as its comparisons.
 *
 * search_batch(x0, x1, u0, u1, gx, gy, cands, nexts, sizes, da, ch, rects, bounds,
 *              need, comfort_need, want_hard)
 *   cands, nexts: float64 buffers (K, 2): the candidate controls and their end states;
 *   sizes: the tiers' lengths (a sequence of ints, summing to K);
 *   da: the point distances of x to the rectangles (a sequence of M floats);
 *   ch, rects: float64 buffers (M, 4): (cx, cy, hx, hy) and (x1, y1, x2, y2);
 *   bounds: (xmin, xmax, ymin, ymax); comfort_need: a float, or None for no comfort test;
 *   want_hard: whether the first admissible candidate is still wanted.
 * Returns (comfortable, admissible): the indices into cands of the best comfortable
 * candidate of the first tier that has one and of the best admissible one of the
 * first tier that has one (-1: none), or None when a key is NaN (the caller scans).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define REJECT_MARGIN 1e-7
#define MAX_TIER 64

static int hits_full(double ax, double ay, double bx, double by, const double *rect, double r) {
    double x1 = rect[0], y1 = rect[1], x2 = rect[2], y2 = rect[3];
    double dx = bx - ax, dy = by - ay;
    double boxes[2][4] = {{x1 - r, y1, x2 + r, y2}, {x1, y1 - r, x2, y2 + r}};
    for (int b = 0; b < 2; b++) {
        double lo_x = boxes[b][0], lo_y = boxes[b][1], hi_x = boxes[b][2], hi_y = boxes[b][3];
        double pq[4][2] = {{-dx, ax - lo_x}, {dx, hi_x - ax}, {-dy, ay - lo_y}, {dy, hi_y - ay}};
        double t0 = 0.0, t1 = 1.0;
        int hit = 1;
        for (int i = 0; i < 4; i++) {
            double p = pq[i][0], q = pq[i][1];
            if (p == 0.0) {
                if (q < 0.0) { hit = 0; break; }
            } else {
                double t = q / p;
                if (p < 0.0) t0 = (t > t0) ? t : t0;   /* Python's max(t0, t) */
                else t1 = (t < t1) ? t : t1;           /* Python's min(t1, t) */
                if (t0 > t1) { hit = 0; break; }
            }
        }
        if (hit) return 1;
    }
    double L2 = dx * dx + dy * dy, r2 = r * r;
    double corners[4][2] = {{x1, y1}, {x2, y1}, {x2, y2}, {x1, y2}};
    for (int i = 0; i < 4; i++) {
        double cx = corners[i][0], cy = corners[i][1], t;
        if (L2 == 0.0) t = 0.0;
        else {
            double v = ((cx - ax) * dx + (cy - ay) * dy) / L2;
            double w = (v > 0.0) ? v : 0.0;            /* max(0.0, v) */
            t = (w < 1.0) ? w : 1.0;                   /* min(1.0, w) */
        }
        double ex = ax + t * dx - cx, ey = ay + t * dy - cy;
        if (ex * ex + ey * ey <= r2) return 1;
    }
    return 0;
}

/* neural.segment_hits: the pre-tests, then the full test */
static int segment_hits(double ax, double ay, double bx, double by, const double *rect, double r) {
    double x1 = rect[0], y1 = rect[1], x2 = rect[2], y2 = rect[3];
    double m = r + REJECT_MARGIN;
    if ((ax < x1 - m && bx < x1 - m) || (ax > x2 + m && bx > x2 + m)
            || (ay < y1 - m && by < y1 - m) || (ay > y2 + m && by > y2 + m))
        return 0;
    double e = REJECT_MARGIN;
    m = r - REJECT_MARGIN;
    if ((x1 - m < bx && bx < x2 + m && y1 + e < by && by < y2 - e)
            || (x1 + e < bx && bx < x2 - e && y1 - m < by && by < y2 + m))
        return 1;
    return hits_full(ax, ay, bx, by, rect, r);
}

typedef struct { double key; Py_ssize_t j; } Cand;

/* the floats of a PySequence_Fast into out (its length); -1 with the error set */
static int read_doubles(PyObject *seq, double *out) {
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
        if (out[i] == -1.0 && PyErr_Occurred()) return -1;
    }
    return 0;
}

static int get_buffer(PyObject *o, Py_buffer *view, Py_ssize_t n, const char *what) {
    if (PyObject_GetBuffer(o, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    if (view->itemsize != sizeof(double) || (view->format && strcmp(view->format, "d") != 0)
            || view->len != n * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd float64 values", what, n);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *search_batch(PyObject *self, PyObject *args) {
    double x0, x1, u0, u1, gx, gy, need;
    PyObject *cands_o, *nexts_o, *sizes_o, *da_o, *ch_o, *rects_o, *bounds_o, *comfort_o;
    int want_h;
    if (!PyArg_ParseTuple(args, "ddddddOOOOOOOdOp", &x0, &x1, &u0, &u1, &gx, &gy, &cands_o, &nexts_o, &sizes_o,
                          &da_o, &ch_o, &rects_o, &bounds_o, &need, &comfort_o, &want_h))
        return NULL;
    int comfort = comfort_o != Py_None;
    double comfort_need = comfort ? PyFloat_AsDouble(comfort_o) : 0.0;
    if (comfort && comfort_need == -1.0 && PyErr_Occurred()) return NULL;
    double xmin, xmax, ymin, ymax;
    if (!PyArg_ParseTuple(bounds_o, "dddd", &xmin, &xmax, &ymin, &ymax)) return NULL;

    PyObject *sizes = PySequence_Fast(sizes_o, "sizes must be a sequence");
    PyObject *da_seq = PySequence_Fast(da_o, "da must be a sequence");
    if (!sizes || !da_seq) { Py_XDECREF(sizes); Py_XDECREF(da_seq); return NULL; }
    Py_ssize_t n_tiers = PySequence_Fast_GET_SIZE(sizes), M = PySequence_Fast_GET_SIZE(da_seq), K = 0;
    for (Py_ssize_t i = 0; i < n_tiers; i++) K += PyLong_AsSsize_t(PySequence_Fast_GET_ITEM(sizes, i));
    Py_buffer cb, nb, chb, rb;
    int got = 0;
    PyObject *result = NULL;
    double *da = PyMem_Malloc((M + 1) * sizeof(double));
    Py_ssize_t *near = PyMem_Malloc((M + 1) * sizeof(Py_ssize_t));
    double *len = PyMem_Malloc((K + 1) * sizeof(double));
    if (!da || !near || !len) { PyErr_NoMemory(); goto done; }
    if (PyErr_Occurred()) goto done;
    if (read_doubles(da_seq, da) < 0) goto done;
    if (get_buffer(cands_o, &cb, 2 * K, "cands") < 0) goto done;
    got = 1;
    if (get_buffer(nexts_o, &nb, 2 * K, "nexts") < 0) goto done;
    got = 2;
    if (get_buffer(ch_o, &chb, 4 * M, "ch") < 0) goto done;
    got = 3;
    if (get_buffer(rects_o, &rb, 4 * M, "rects") < 0) goto done;
    got = 4;
    const double *c = cb.buf, *xn = nb.buf, *ch = chb.buf, *rects = rb.buf;

    /* the batch's segment lengths (as admissible) and the rectangles near x */
    double l_max = -INFINITY;
    for (Py_ssize_t k = 0; k < K; k++) {
        double ex = xn[2 * k] - x0, ey = xn[2 * k + 1] - x1;
        len[k] = sqrt(ex * ex + ey * ey);
        if (k == 0 || len[k] > l_max) l_max = len[k];   /* float(L.max()) */
    }
    double top = need;
    if (comfort && comfort_need > need) top = comfort_need;   /* max(need, comfort_need) */
    Py_ssize_t n_near = 0;
    for (Py_ssize_t m = 0; m < M; m++)
        if (da[m] - l_max < top + 1e-9) near[n_near++] = m;
    double need_in = need - REJECT_MARGIN, comf_in = comfort_need - REJECT_MARGIN;

    Py_ssize_t b_c = -1, b_h_first = -1, j = 0;
    for (Py_ssize_t ti = 0; ti < n_tiers; ti++) {
        Py_ssize_t size = PyLong_AsSsize_t(PySequence_Fast_GET_ITEM(sizes, ti));
        if (size > MAX_TIER) { PyErr_SetString(PyExc_ValueError, "a tier of more than 64 candidates"); goto done; }
        Cand cs[MAX_TIER];
        int n = 0;
        for (Py_ssize_t q = 0; q < size; q++, j++) {
            double n0 = xn[2 * j], n1 = xn[2 * j + 1];
            if (xmin <= n0 && n0 <= xmax && ymin <= n1 && n1 <= ymax) {
                double ex = c[2 * j] - u0, ey = c[2 * j + 1] - u1, fx = n0 - gx, fy = n1 - gy;
                double key = sqrt(ex * ex + ey * ey) + 1e-3 * sqrt(fx * fx + fy * fy);
                if (key != key) { result = Py_NewRef(Py_None); goto done; }   /* NaN: the caller scans */
                /* insertion by (key, j): Python's sort of the (key, j, ...) tuples */
                int p = n++;
                while (p > 0 && cs[p - 1].key > key) { cs[p] = cs[p - 1]; p--; }
                cs[p].key = key;
                cs[p].j = j;
            }
        }
        Py_ssize_t tb_c = -1, tb_h = -1;
        int want = want_h;
        for (int i = 0; i < n; i++) {
            Py_ssize_t k = cs[i].j;
            double n0 = xn[2 * k], n1 = xn[2 * k + 1], lk = len[k];
            int hard = 1, comf = 1;
            for (Py_ssize_t a = 0; a < n_near; a++) {
                Py_ssize_t m = near[a];
                const double *q4 = ch + 4 * m, *rect = rects + 4 * m;
                double qx = fabs(n0 - q4[0]) - q4[2], qy = fabs(n1 - q4[1]) - q4[3];
                qx = (qx > 0.0) ? qx : 0.0;
                qy = (qy > 0.0) ? qy : 0.0;
                double d_b = sqrt(qx * qx + qy * qy);
                double low = (da[m] + d_b - lk) * 0.5;
                if (low < need && (d_b < need_in || segment_hits(x0, x1, n0, n1, rect, need))) {
                    hard = comf = 0;
                    break;
                }
                if (comf && comfort && low < comfort_need
                        && (d_b < comf_in || segment_hits(x0, x1, n0, n1, rect, comfort_need))) {
                    comf = 0;
                    if (!want) break;
                }
            }
            if (!hard) continue;
            if (want) {
                tb_h = k;
                want = 0;
                if (!comfort) break;
            }
            if (comf && comfort) {
                tb_c = k;
                break;
            }
        }
        if (want_h && tb_h >= 0) {
            b_h_first = tb_h;
            want_h = 0;
            if (!comfort) break;
        }
        if (tb_c >= 0) {
            b_c = tb_c;
            break;
        }
    }
    result = Py_BuildValue("nn", b_c, b_h_first);
done:
    if (got >= 4) PyBuffer_Release(&rb);
    if (got >= 3) PyBuffer_Release(&chb);
    if (got >= 2) PyBuffer_Release(&nb);
    if (got >= 1) PyBuffer_Release(&cb);
    PyMem_Free(da);
    PyMem_Free(near);
    PyMem_Free(len);
    Py_DECREF(sizes);
    Py_DECREF(da_seq);
    return result;
}


/* SafetyFilter.point_dist_list: the distances of (px, py) to the rectangles, into out */
static void point_dists(double px, double py, const double *ch, Py_ssize_t M, double *out) {
    for (Py_ssize_t m = 0; m < M; m++) {
        const double *q4 = ch + 4 * m;
        double qx = fabs(px - q4[0]) - q4[2], qy = fabs(py - q4[1]) - q4[3];
        qx = (qx > 0.0) ? qx : 0.0;
        qy = (qy > 0.0) ? qy : 0.0;
        out[m] = sqrt(qx * qx + qy * qy);
    }
}

static PyObject *as_list(const double *v, Py_ssize_t n) {
    PyObject *out = PyList_New(n);
    if (!out) return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(v[i]);
        if (!f) { Py_DECREF(out); return NULL; }
        PyList_SET_ITEM(out, i, f);
    }
    return out;
}

/* point_dist_list(px, py, ch) -> list of M floats */
static PyObject *point_dist_list(PyObject *self, PyObject *args) {
    double px, py;
    PyObject *ch_o;
    if (!PyArg_ParseTuple(args, "ddO", &px, &py, &ch_o)) return NULL;
    Py_buffer chb;
    if (PyObject_GetBuffer(ch_o, &chb, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    if (chb.itemsize != sizeof(double) || chb.len % (4 * sizeof(double))) {
        PyBuffer_Release(&chb);
        PyErr_SetString(PyExc_ValueError, "ch: expected float64 (M, 4)");
        return NULL;
    }
    Py_ssize_t M = chb.len / (4 * sizeof(double));
    double *d = PyMem_Malloc((M + 1) * sizeof(double));
    PyObject *out = NULL;
    if (!d) PyErr_NoMemory();
    else {
        point_dists(px, py, chb.buf, M, d);
        out = as_list(d, M);
    }
    PyMem_Free(d);
    PyBuffer_Release(&chb);
    return out;
}

/* step_check(x0, x1, n0, n1, half, da, ch, rects, need, comfort, body_radius)
 *   The rollout loop's test of the held proposal's step x -> n (its end point in the workspace):
 *   per rectangle the Lipschitz bound (d(x) + d(n)) / 2 - half < need, then the end point's
 *   distance or segment_hits; half = |n - x| / 2 (math.hypot, from the caller).
 *   comfort: None, or the comfort margin, for the comfort band's test with
 *   need_c = need + min(comfort, max(min(da) - body_radius - 1e-6, 0)) (SafetyFilter.comfort_need).
 * Returns (admissible, comfortable or None, the end point's distances as a list or None when
 * not admissible). */
static PyObject *step_check(PyObject *self, PyObject *args) {
    double x0, x1, n0, n1, half, need, body_r;
    PyObject *da_o, *ch_o, *rects_o, *comfort_o;
    if (!PyArg_ParseTuple(args, "dddddOOOdOd", &x0, &x1, &n0, &n1, &half, &da_o, &ch_o, &rects_o, &need,
                          &comfort_o, &body_r))
        return NULL;
    PyObject *da_seq = PySequence_Fast(da_o, "da must be a sequence");
    if (!da_seq) return NULL;
    Py_ssize_t M = PySequence_Fast_GET_SIZE(da_seq);
    Py_buffer chb, rb;
    int got = 0;
    PyObject *result = NULL;
    double *da = PyMem_Malloc((2 * M + 1) * sizeof(double));
    if (!da) { PyErr_NoMemory(); goto done; }
    double *db = da + M;
    if (read_doubles(da_seq, da) < 0) goto done;
    if (get_buffer(ch_o, &chb, 4 * M, "ch") < 0) goto done;
    got = 1;
    if (get_buffer(rects_o, &rb, 4 * M, "rects") < 0) goto done;
    got = 2;
    const double *rects = rb.buf;
    point_dists(n0, n1, chb.buf, M, db);
    double need_in = need - REJECT_MARGIN;
    for (Py_ssize_t m = 0; m < M; m++) {
        if ((da[m] + db[m]) * 0.5 - half < need
                && (db[m] < need_in || segment_hits(x0, x1, n0, n1, rects + 4 * m, need))) {
            result = Py_BuildValue("OOO", Py_False, Py_None, Py_None);
            goto done;
        }
    }
    PyObject *comf = Py_None;
    if (comfort_o != Py_None && M > 0) {
        double comfort = PyFloat_AsDouble(comfort_o);
        if (comfort == -1.0 && PyErr_Occurred()) goto done;
        double lo = da[0];
        for (Py_ssize_t m = 1; m < M; m++) lo = (da[m] < lo) ? da[m] : lo;   /* Python's min(dx) */
        double g0 = lo - body_r - 1e-6;
        double v = (0.0 > g0) ? 0.0 : g0;                                  /* max(g0, 0.0) */
        double need_c = need + ((v < comfort) ? v : comfort);               /* min(comfort, v) */
        double need_c_in = need_c - REJECT_MARGIN;
        comf = Py_True;
        for (Py_ssize_t m = 0; m < M; m++) {
            if ((da[m] + db[m]) * 0.5 - half < need_c
                    && (db[m] < need_c_in || segment_hits(x0, x1, n0, n1, rects + 4 * m, need_c))) {
                comf = Py_False;
                break;
            }
        }
    }
    PyObject *dbl = as_list(db, M);
    if (dbl) result = Py_BuildValue("OON", Py_True, comf, dbl);
done:
    if (got >= 2) PyBuffer_Release(&rb);
    if (got >= 1) PyBuffer_Release(&chb);
    PyMem_Free(da);
    Py_DECREF(da_seq);
    return result;
}

static PyMethodDef methods[] = {
    {"search_batch", search_batch, METH_VARARGS,
     "The safety filter's search over one batch of tiers (see the module's source for the arguments)."},
    {"point_dist_list", point_dist_list, METH_VARARGS, "The distances of a point to the rectangles (ch: (M, 4)), a list."},
    {"step_check", step_check, METH_VARARGS, "The rollout loop's test of the held proposal's step (see the source)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_filtercore",
                                    "The S1 safety filter's candidate search, compiled.", -1, methods};

PyMODINIT_FUNC PyInit__filtercore(void) { return PyModule_Create(&module); }
