/* Compiled fixed-step RK4 of the building model over one sampling period (agrefine_sim.building).
 *
 * The right-hand side of both models is building.py's one formula (_slope there, slope here):
 *
 *     g_i = ((((L x)_i + cst_i) + (vent_i (x_i - tu)) scale) + c (tb - (x_i + 273.15)^4)
 *
 * Model(*, l_indptr, l_indices, l_data, m_indptr, m_indices, m_data, inputs, b, c) is the building model:
 * the conduction matrix L (n, n + 1) and the ventilation mixing M (n, p = inputs) in CSR form (indptr int64
 * (n+1,), indices int64 (nnz,), data float64 (nnz,); L may hold padding entries, column n, coefficient 0.0),
 * checked and copied once. flow(model, x, u, w_term, tu, tb, h, steps, out, lo, hi)
 * integrates every row r of x (rows, n) under g with cst = w_term, vent = M u, scale = b,
 *
 * with the row's input u (rows, p) and held disturbance terms w_term (rows, n), tu and tb (rows,) or
 * (rows, 1), for `steps` classical RK4 steps of h s.
 * It writes the end state to out (rows, n) and the componentwise min/max over the initial state and every
 * stage state to lo, hi (rows, n); NaN propagates into both. It returns (least, greatest): the least entry
 * of lo and the greatest of hi over every row (NaN if any is NaN; inf, -inf for no rows), so that a caller
 * can test a whole batch against a domain without reducing the arrays.
 *
 * Restricted(*, pos, pos_others, l_indptr, l_indices, l_data, c) is the restricted model of the rooms `dims`
 * (building.py's `restrict`), whose right-hand side reads the states deps ⊇ dims: g with L xd for L x,
 * x_i = xd[pos_i], scale = 1 and tb = -0 (its cst holds the occupants' term, its vent the factor b), with
 * the integrated states at the positions pos (|dims|,) of xd (|deps|,), the other states at pos_others
 * (|deps| - |dims|,) (together a permutation of the deps), L (|dims|, |deps| + 1) in CSR form (padding:
 * column |deps|). flow_dims(model, x, others, cst, vent, tu, h, steps, out, lo, hi) is flow's (out, lo, hi
 * and the returned extent) for x (rows, |dims|), the other states read from others
 * (rows, 2 steps + 1, |deps| - |dims|) at the stage's half-step node (step s: 2s, 2s+1, 2s+1, 2s+2),
 * cst, vent (rows, |dims|), tu (rows,) or (rows, 1).
 *
 * Every array is float64 (the CSR indptr and indices, pos and pos_others int64), of exactly these shapes
 * (every size product checked for overflow), C-contiguous (the models' arrays any strides: they are
 * copied), out, lo, hi writable; else TypeError (kind, dimensions, layout) or ValueError (shape, range)
 * naming the argument. The work is rows x steps x (n + nnz) (nothing when there are no rows or no
 * states): the caller bounds steps (agrefine.settings.MAX_RK4_STEPS).
 *
 * The floating-point operations are those of building.py's numpy `_slope` and agrefine.systems.rk4, in
 * the same order (compiled with -ffp-contract=off: no fused multiply-add), each row's on its own (flow: four
 * rows at a time in vector lanes, each lane one row's scalar operations), except
 * the products numpy leaves to BLAS (the dense model's `x @ L.T`, `u @ M.T`, the restricted model's
 * `xd @ L.T`: any summation order and fused multiply-adds): here they are sums over the nonzeros in
 * column order, like scipy's CSR product of the sparse model.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <math.h>
#include <string.h>

#define KELVIN 273.15

/* (x + 273.15)^4 as numpy's _slope computes it: the sum squared, squared again. */
static inline double kelvin4(double x)
{
    double y = x + KELVIN;
    y *= y;
    return y * y;
}

/* g_i of the header from lx = (L x)_i: building.py's _slope, operation for operation. */
static inline double slope(double lx, double x, double cst, double vent, double tu, double scale, double tb,
                           double c)
{
    double s = lx;
    const double y = kelvin4(x);
    s += cst;
    s += (vent * (x - tu)) * scale;
    s += c * (tb - y);
    return s;
}

typedef struct {
    const int64_t *indptr, *indices;
    const double *data;
    int64_t width;  /* the entries of every row, if all rows have as many (padded), else 0 */
} csr_t;

typedef struct {
    Py_ssize_t n, p;
    csr_t l, m;
    double b, c;
} model_t;

/* fixed(a, rows, width, x, out) with width a constant for the widths 1-8 (each its own unrolled copy), then
 * return; for other widths it falls through to the caller's general loop. */
#define BY_WIDTH(fixed, a, rows, x, out)                                  \
    switch ((a)->width) {                                                \
    case 1: fixed(a, rows, 1, x, out); return;                           \
    case 2: fixed(a, rows, 2, x, out); return;                           \
    case 3: fixed(a, rows, 3, x, out); return;                           \
    case 4: fixed(a, rows, 4, x, out); return;                           \
    case 5: fixed(a, rows, 5, x, out); return;                           \
    case 6: fixed(a, rows, 6, x, out); return;                           \
    case 7: fixed(a, rows, 7, x, out); return;                           \
    case 8: fixed(a, rows, 8, x, out); return;                           \
    }

/* out = A x for one row, A's rows of `width` entries each (a constant: unrolled). */
static inline __attribute__((always_inline)) void product_fixed(const csr_t *a, Py_ssize_t rows, const int width,
                                                                const double *x, double *out)
{
    for (Py_ssize_t i = 0; i < rows; i++) {
        const int64_t *ix = a->indices + i * width;
        const double *d = a->data + i * width;
        double s = 0.0;
        for (int k = 0; k < width; k++)
            s += d[k] * x[ix[k]];
        out[i] = s;
    }
}

/* out = A x for one row, A's rows in CSR order. */
static void product(const csr_t *a, Py_ssize_t rows, const double *x, double *out)
{
    BY_WIDTH(product_fixed, a, rows, x, out)  /* the padded conduction matrices of buildings: up to 7 neighbours */
    for (Py_ssize_t i = 0; i < rows; i++) {
        double s = 0.0;
        for (int64_t k = a->indptr[i]; k < a->indptr[i + 1]; k++)
            s += a->data[k] * x[a->indices[k]];
        out[i] = s;
    }
}

/* lo, hi = min/max(lo, hi, x) without NaN checks (minsd/maxsd keep lo, hi when x is NaN); see
 * integrate for where NaN goes. */
static inline void observe(const double *x, double *lo, double *hi, Py_ssize_t n)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = x[i];
        lo[i] = v < lo[i] ? v : lo[i];
        hi[i] = v > hi[i] ? v : hi[i];
    }
}

/* Rows are integrated LANES at a time, interleaved: slot i of lane g at [i * LANES + g]. Every lane does
 * exactly the scalar operations of one row, in the same order (the inner loops over the lanes only let
 * the compiler use vector instructions, which round each operation as the scalar ones do). */
#define LANES 4

/* out = A x for the lanes, A's rows of `width` entries each (a constant: unrolled). */
static inline __attribute__((always_inline)) void lanes_fixed(const csr_t *a, Py_ssize_t rows, const int width,
                                                              const double *restrict x, double *restrict out)
{
    for (Py_ssize_t i = 0; i < rows; i++) {
        const int64_t *ix = a->indices + i * width;
        const double *d = a->data + i * width;
        double s[LANES];
        for (int g = 0; g < LANES; g++) s[g] = 0.0;
        for (int k = 0; k < width; k++) {
            const double *xk = x + ix[k] * LANES;
            for (int g = 0; g < LANES; g++) s[g] += d[k] * xk[g];
        }
        for (int g = 0; g < LANES; g++) out[i * LANES + g] = s[g];
    }
}

/* out = A x for the lanes, A's rows in CSR order: product() lane by lane. */
static void product_lanes(const csr_t *a, Py_ssize_t rows, const double *restrict x, double *restrict out)
{
    BY_WIDTH(lanes_fixed, a, rows, x, out)
    for (Py_ssize_t i = 0; i < rows; i++) {
        double s[LANES];
        for (int g = 0; g < LANES; g++) s[g] = 0.0;
        for (int64_t k = a->indptr[i]; k < a->indptr[i + 1]; k++) {
            const double *xk = x + a->indices[k] * LANES;
            for (int g = 0; g < LANES; g++) s[g] += a->data[k] * xk[g];
        }
        for (int g = 0; g < LANES; g++) out[i * LANES + g] = s[g];
    }
}

/* out = g(x) for the lanes (slope, each lane one row); vu: M u, wt: w_term (n lanes), tu, tb (one lane each). */
static void rhs_lanes(const model_t *m, const double *restrict x, const double *restrict vu,
                      const double *restrict wt, const double *restrict tu, const double *restrict tb,
                      double *restrict out)
{
    product_lanes(&m->l, m->n, x, out);
    for (Py_ssize_t i = 0; i < m->n; i++)
        for (int g = 0; g < LANES; g++) {
            const Py_ssize_t j = i * LANES + g;
            out[j] = slope(out[j], x[j], wt[j], vu[j], tu[g], m->b, tb[g], m->c);
        }
}

/* xs = x + a k for the n slots of the lanes. */
static inline void stage_lanes(Py_ssize_t n, const double *restrict x, double a, const double *restrict k,
                               double *restrict xs)
{
    for (Py_ssize_t i = 0; i < n; i++)
        for (int g = 0; g < LANES; g++) xs[i * LANES + g] = x[i * LANES + g] + a * k[i * LANES + g];
}

/* lo, hi = min/max(lo, hi, x) for the n slots of the lanes, as observe(). */
static inline void observe_lanes(Py_ssize_t n, const double *restrict x, double *restrict lo, double *restrict hi)
{
    for (Py_ssize_t i = 0; i < n; i++)
        for (int g = 0; g < LANES; g++) {
            const Py_ssize_t j = i * LANES + g;
            double v = x[j];
            lo[j] = v < lo[j] ? v : lo[j];
            hi[j] = v > hi[j] ? v : hi[j];
        }
}

/* (h/6) (k1 + 2 k2 + 2 k3 + k4) for one slot, in rk4's order: ((2 k2 + k1) + 2 k3) + k4, times h/6. */
static inline double increment(double h6, double k1, double k2, double k3, double k4)
{
    double acc = 2 * k2;
    acc += k1;
    acc += 2 * k3;
    acc += k4;
    return acc * h6;
}

/* x + (h/6) (k1 + 2 k2 + 2 k3 + k4), in that order, for the n slots of the lanes. */
static inline void step_lanes(Py_ssize_t n, double h6, const double *restrict k1, const double *restrict k2,
                              const double *restrict k3, const double *restrict k4, double *restrict x)
{
    for (Py_ssize_t i = 0; i < n; i++)
        for (int g = 0; g < LANES; g++) {
            const Py_ssize_t j = i * LANES + g;
            x[j] = x[j] + increment(h6, k1[j], k2[j], k3[j], k4[j]);
        }
}

/* The rows LANES at a time (the last group's spare lanes repeat its last row; their results are dropped);
 * work: 11 (n + 1) LANES doubles. The stage states x, xs have a slot n holding 0.0, which
 * the padding entries of L (index n, coefficient 0.0) read: s + 0.0 * 0.0 is s exactly (s is never -0:
 * it starts at +0.0), and equal row lengths keep the inner loop's branch predictable.
 * NaN: a state NaN in component i (the initial one or a stage state) makes the slope computed from it
 * NaN there (g_i reads x_i in its (x_i + 273.15)^4), hence the step's combination of the slopes and the
 * next state, and so every later state: some observed state is NaN in component i exactly when the
 * end state is. So lo, hi are set to NaN where the end state is, which is numpy's NaN-propagating
 * min/max, and the min/max on the way skip the NaN checks. */
static void integrate(const model_t *m, Py_ssize_t rows, long steps, double h, const double *x0,
                      const double *u, const double *w_term, const double *tu, const double *tb,
                      double *out, double *lo, double *hi, double *work, double *least, double *greatest)
{
    int nan = 0;
    double lst = INFINITY, grt = -INFINITY;
    Py_ssize_t n = m->n, n1 = (n + 1) * LANES;
    double *x = work, *xs = x + n1, *k1 = xs + n1, *k2 = k1 + n1, *k3 = k2 + n1, *k4 = k3 + n1,
           *vu = k4 + n1, *wt = vu + n1, *l = wt + n1, *hh = l + n1, *row = hh + n1;
    double tug[LANES], tbg[LANES];
    double h2 = h / 2, h6 = h / 6;
    for (int g = 0; g < LANES; g++) x[n * LANES + g] = xs[n * LANES + g] = 0.0;
    for (Py_ssize_t r0 = 0; r0 < rows; r0 += LANES) {
        for (int g = 0; g < LANES; g++) {
            const Py_ssize_t r = r0 + g < rows ? r0 + g : rows - 1;
            product(&m->m, n, u + r * m->p, row);
            for (Py_ssize_t i = 0; i < n; i++) {
                vu[i * LANES + g] = row[i];
                x[i * LANES + g] = x0[r * n + i];
                wt[i * LANES + g] = w_term[r * n + i];
            }
            tug[g] = tu[r];
            tbg[g] = tb[r];
        }
        memcpy(l, x, n * LANES * sizeof(double));
        memcpy(hh, x, n * LANES * sizeof(double));
        for (long s = 0; s < steps; s++) {
            rhs_lanes(m, x, vu, wt, tug, tbg, k1);
            stage_lanes(n, x, h2, k1, xs);
            observe_lanes(n, xs, l, hh);
            rhs_lanes(m, xs, vu, wt, tug, tbg, k2);
            stage_lanes(n, x, h2, k2, xs);
            observe_lanes(n, xs, l, hh);
            rhs_lanes(m, xs, vu, wt, tug, tbg, k3);
            stage_lanes(n, x, h, k3, xs);
            observe_lanes(n, xs, l, hh);
            rhs_lanes(m, xs, vu, wt, tug, tbg, k4);
            step_lanes(n, h6, k1, k2, k3, k4, x);
            observe_lanes(n, x, l, hh);
        }
        for (int g = 0; g < LANES && r0 + g < rows; g++) {
            const Py_ssize_t r = r0 + g;
            for (Py_ssize_t i = 0; i < n; i++) {
                const Py_ssize_t j = i * LANES + g;
                if (x[j] != x[j]) l[j] = hh[j] = x[j];
                nan |= l[j] != l[j] || hh[j] != hh[j];
                lst = l[j] < lst ? l[j] : lst;
                grt = hh[j] > grt ? hh[j] : grt;
                out[r * n + i] = x[j];
                lo[r * n + i] = l[j];
                hi[r * n + i] = hh[j];
            }
        }
    }
    *least = nan ? NAN : lst;
    *greatest = nan ? NAN : grt;
}

/* The restricted model (flow_dims): rows in turn; work: 6 |dims| + |deps| + 1 doubles; the row r of
 * others at others + r * others_row ((2 steps + 1) |others| doubles). */
typedef struct {
    Py_ssize_t d, o;  /* |dims|, |deps| - |dims| */
    const int64_t *pos, *pos_others;
    csr_t l;
    double c;
} restricted_t;

/* Stage state x (d,) and the others at node `node` into xd; out = g(xd) for the row's cst, vent, tu. */
static void rhs_dims(const restricted_t *m, const double *x, const double *others_row, long node, double *xd,
                     const double *cst, const double *vent, double tu, double *out)
{
    const double *oth = others_row + node * m->o;
    for (Py_ssize_t k = 0; k < m->o; k++) xd[m->pos_others[k]] = oth[k];
    for (Py_ssize_t i = 0; i < m->d; i++) xd[m->pos[i]] = x[i];
    product(&m->l, m->d, xd, out);
    for (Py_ssize_t i = 0; i < m->d; i++)
        out[i] = slope(out[i], x[i], cst[i], vent[i], tu, 1.0, -0.0, m->c);
}

static void integrate_dims(const restricted_t *m, Py_ssize_t rows, long steps, double h, const double *x0,
                           const double *others, Py_ssize_t others_row, const double *cst, const double *vent,
                           const double *tu, double *out, double *lo, double *hi, double *work, double *least,
                           double *greatest)
{
    int nan = 0;
    double lst = INFINITY, grt = -INFINITY;
    Py_ssize_t d = m->d, ndeps = m->d + m->o;
    double *x = work, *xs = x + d, *k1 = xs + d, *k2 = k1 + d, *k3 = k2 + d, *k4 = k3 + d, *xd = k4 + d;
    double h2 = h / 2, h6 = h / 6;
    xd[ndeps] = 0.0;  /* what L's padding entries read */
    for (Py_ssize_t r = 0; r < rows; r++) {
        const double *oth = others + r * others_row, *cr = cst + r * d, *vr = vent + r * d;
        double *l = lo + r * d, *hh = hi + r * d;
        memcpy(x, x0 + r * d, d * sizeof(double));
        memcpy(l, x, d * sizeof(double));
        memcpy(hh, x, d * sizeof(double));
        for (long s = 0; s < steps; s++) {
            rhs_dims(m, x, oth, 2 * s, xd, cr, vr, tu[r], k1);
            for (Py_ssize_t i = 0; i < d; i++) xs[i] = x[i] + h2 * k1[i];
            observe(xs, l, hh, d);
            rhs_dims(m, xs, oth, 2 * s + 1, xd, cr, vr, tu[r], k2);
            for (Py_ssize_t i = 0; i < d; i++) xs[i] = x[i] + h2 * k2[i];
            observe(xs, l, hh, d);
            rhs_dims(m, xs, oth, 2 * s + 1, xd, cr, vr, tu[r], k3);
            for (Py_ssize_t i = 0; i < d; i++) xs[i] = x[i] + h * k3[i];
            observe(xs, l, hh, d);
            rhs_dims(m, xs, oth, 2 * s + 2, xd, cr, vr, tu[r], k4);
            for (Py_ssize_t i = 0; i < d; i++)
                x[i] = x[i] + increment(h6, k1[i], k2[i], k3[i], k4[i]);
            observe(x, l, hh, d);
        }
        for (Py_ssize_t i = 0; i < d; i++) {  /* NaN: as in integrate (each slope reads its own x_i) */
            if (x[i] != x[i]) l[i] = hh[i] = x[i];
            nan |= l[i] != l[i] || hh[i] != hh[i];
            lst = l[i] < lst ? l[i] : lst;
            grt = hh[i] > grt ? hh[i] : grt;
        }
        memcpy(out + r * d, x, d * sizeof(double));
    }
    *least = nan ? NAN : lst;
    *greatest = nan ? NAN : grt;
}

/* ---- arguments: every buffer checked ---- */

static const char *kind_name(char kind) { return kind == 'd' ? "float64" : "int64"; }

static const char *dims_name(int ndim)
{
    return ndim < 0 ? "1-d or 2-d" : ndim == 1 ? "1-d" : ndim == 2 ? "2-d" : "3-d";
}

/* b: a view of o, ndim dimensions (-1: 1 or 2) of kind 'd' (float64) or 'q' (int64), C-contiguous if
 * `contiguous`, writable if `writable`; 0, or -1 with a TypeError naming the argument (b released: b->obj NULL). */
static int view(Py_buffer *b, PyObject *o, const char *fn, const char *name, char kind, int ndim, int writable,
                int contiguous)
{
    b->obj = NULL;
    if (PyObject_GetBuffer(o, b, PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0) {
        b->obj = NULL;
        if (PyErr_ExceptionMatches(PyExc_MemoryError))
            return -1;
        PyObject *type, *value, *tb;
        PyErr_Fetch(&type, &value, &tb);
        PyErr_NormalizeException(&type, &value, &tb);
        PyErr_Format(PyExc_TypeError, "_rk4.%s: %s: expected a %s%s %s array, got %.100s (%S)", fn, name,
                     writable ? "writable " : "", dims_name(ndim), kind_name(kind), Py_TYPE(o)->tp_name,
                     value ? value : Py_None);
        Py_XDECREF(type), Py_XDECREF(value), Py_XDECREF(tb);
        return -1;
    }
    const char *f = b->format ? b->format : "B";
#if __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    while (*f == '@' || *f == '=' || *f == '<') f++;
#else
    while (*f == '@' || *f == '=' || *f == '>' || *f == '!') f++;
#endif
    int ok = (ndim < 0 ? b->ndim == 1 || b->ndim == 2 : b->ndim == ndim) && f[0] && !f[1] && b->itemsize == 8
             && (kind == 'd' ? f[0] == 'd' : f[0] == 'q' || f[0] == 'l');
    if (!ok)
        PyErr_Format(PyExc_TypeError, "_rk4.%s: %s: expected a %s %s array, got %d-d of format '%.20s'", fn, name,
                     dims_name(ndim), kind_name(kind), b->ndim, b->format ? b->format : "B");
    else if (contiguous && !PyBuffer_IsContiguous(b, 'C'))
        PyErr_Format(PyExc_TypeError, "_rk4.%s: %s: not C-contiguous", fn, name);
    else
        return 0;
    PyBuffer_Release(b);
    return -1;
}

/* The shape of b is (n0, n1, n2)[:ndim]; else -1 with a ValueError naming the argument. */
static int shaped(const Py_buffer *b, const char *fn, const char *name, Py_ssize_t n0, Py_ssize_t n1, Py_ssize_t n2)
{
    const Py_ssize_t want[3] = {n0, n1, n2};
    for (int i = 0; i < b->ndim; i++)
        if (b->shape[i] != want[i]) {
            char got[80], exp[80];
            int g = 0, e = 0;
            for (int j = 0; j < b->ndim; j++) {
                g += snprintf(got + g, sizeof got - g, j ? ", %zd" : "%zd", b->shape[j]);
                e += snprintf(exp + e, sizeof exp - e, j ? ", %zd" : "%zd", want[j]);
            }
            PyErr_Format(PyExc_ValueError, "_rk4.%s: %s: shape (%s), expected (%s)", fn, name, got, exp);
            return -1;
        }
    return 0;
}

/* PyMem_Malloc of (k a + b) items of `item` bytes (*bytes), every product and sum checked (k 0: a + b); NULL
 * with MemoryError if it overflows or fails. */
static void *sized_malloc(size_t *bytes, Py_ssize_t a, Py_ssize_t b, Py_ssize_t k, size_t item)
{
    Py_ssize_t count;
    void *mem = NULL;
    if (a >= 0 && b >= 0 && !__builtin_mul_overflow(a, k ? k : 1, &count) && !__builtin_add_overflow(count, b, &count)
        && !__builtin_mul_overflow((size_t)count, item, bytes))
        mem = PyMem_Malloc(*bytes ? *bytes : 1);
    if (mem == NULL)
        PyErr_NoMemory();
    return mem;
}

/* tu, tb: a C-contiguous float64 array of shape (rows,) or (rows, 1). */
static int column(Py_buffer *b, PyObject *o, const char *fn, const char *name, Py_ssize_t rows)
{
    if (view(b, o, fn, name, 'd', -1, 0, 1) < 0)
        return -1;
    return shaped(b, fn, name, rows, 1, 0);
}

/* A CSR matrix of `rows` rows and `cols` columns from the arrays named prefix_indptr, _indices, _data (1-d,
 * any strides), checked and copied into *mem (PyMem): 0, or -1 with an error. */
static int csr(const char *fn, const char *prefix, PyObject *ip_o, PyObject *ix_o, PyObject *da_o, Py_ssize_t rows,
               Py_ssize_t cols, csr_t *a, void **mem)
{
    Py_buffer ip, ix, da;
    char n_ip[32], n_ix[32], n_da[32];
    snprintf(n_ip, sizeof n_ip, "%s_indptr", prefix);
    snprintf(n_ix, sizeof n_ix, "%s_indices", prefix);
    snprintf(n_da, sizeof n_da, "%s_data", prefix);
    int rc = -1;
    ix.obj = da.obj = NULL;
    if (view(&ip, ip_o, fn, n_ip, 'q', 1, 0, 0) || view(&ix, ix_o, fn, n_ix, 'q', 1, 0, 0)
        || view(&da, da_o, fn, n_da, 'd', 1, 0, 0))
        goto done;
    Py_ssize_t nnz = da.shape[0];
    size_t bytes;
    if (shaped(&ip, fn, n_ip, rows + 1, 0, 0) || shaped(&ix, fn, n_ix, nnz, 0, 0))
        goto done;
    int64_t *buf = sized_malloc(&bytes, rows + 1, 2 * nnz, 0, sizeof(int64_t));  /* 2 nnz: nnz doubles exist */
    if (buf == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    *mem = buf;
    int64_t *indptr = buf, *indices = buf + rows + 1;
    double *data = (double *)(indices + nnz);
    for (Py_ssize_t i = 0; i <= rows; i++) indptr[i] = *(int64_t *)((char *)ip.buf + i * ip.strides[0]);
    for (Py_ssize_t k = 0; k < nnz; k++) {
        indices[k] = *(int64_t *)((char *)ix.buf + k * ix.strides[0]);
        data[k] = *(double *)((char *)da.buf + k * da.strides[0]);
    }
    a->indptr = indptr, a->indices = indices, a->data = data;
    if (indptr[0] != 0 || indptr[rows] != nnz) {
        PyErr_Format(PyExc_ValueError, "_rk4.%s: %s: does not span the matrix (0 to len(%s))", fn, n_ip, n_da);
        goto done;
    }
    a->width = rows ? indptr[1] : 0;
    for (Py_ssize_t i = 0; i < rows; i++) {
        if (indptr[i] > indptr[i + 1]) {
            PyErr_Format(PyExc_ValueError, "_rk4.%s: %s: decreases", fn, n_ip);
            goto done;
        }
        if (indptr[i + 1] - indptr[i] != a->width)
            a->width = 0;
    }
    for (Py_ssize_t k = 0; k < nnz; k++)
        if (indices[k] < 0 || indices[k] >= cols) {
            PyErr_Format(PyExc_ValueError, "_rk4.%s: %s: column index out of range [0, %zd)", fn, n_ix, cols);
            goto done;
        }
    rc = 0;
done:
    PyBuffer_Release(&ip), PyBuffer_Release(&ix), PyBuffer_Release(&da);
    return rc;
}

/* The keyword-only arguments kw[0..count) all given (o[i] != NULL); else -1 with a TypeError. */
static int given(const char *fn, char **kw, PyObject **o, int count)
{
    for (int i = 0; i < count; i++)
        if (o[i] == NULL) {
            PyErr_Format(PyExc_TypeError, "_rk4.%s: missing keyword argument '%s'", fn, kw[i]);
            return -1;
        }
    return 0;
}

/* ---- Model, Restricted: the models, checked and copied once ---- */

typedef struct {
    PyObject_HEAD
    model_t m;
    void *l_mem, *m_mem;
} Model;

static void Model_dealloc(Model *self)
{
    PyMem_Free(self->l_mem);
    PyMem_Free(self->m_mem);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *Model_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{
    static char *kw[] = {"l_indptr", "l_indices", "l_data", "m_indptr", "m_indices", "m_data", "inputs", "b", "c",
                         NULL};
    PyObject *o[9] = {NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "|$OOOOOOOOO:Model", kw, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                                     &o[6], &o[7], &o[8])
        || given("Model", kw, o, 9) < 0)
        return NULL;
    Py_ssize_t p = PyNumber_AsSsize_t(o[6], PyExc_OverflowError);
    if (p == -1 && PyErr_Occurred())
        return NULL;
    double b = PyFloat_AsDouble(o[7]);
    if (b == -1.0 && PyErr_Occurred())
        return NULL;
    double c = PyFloat_AsDouble(o[8]);
    if (c == -1.0 && PyErr_Occurred())
        return NULL;
    if (p < 0) {
        PyErr_SetString(PyExc_ValueError, "_rk4.Model: inputs: negative");
        return NULL;
    }
    Py_buffer ip;  /* the rooms n: len(l_indptr) - 1 */
    if (view(&ip, o[0], "Model", "l_indptr", 'q', 1, 0, 0) < 0)
        return NULL;
    Py_ssize_t n = ip.shape[0] - 1;
    PyBuffer_Release(&ip);
    if (n < 0) {
        PyErr_SetString(PyExc_ValueError, "_rk4.Model: l_indptr: empty (n + 1 entries for n rooms)");
        return NULL;
    }
    Model *self = (Model *)type->tp_alloc(type, 0);
    if (self == NULL)
        return NULL;
    self->m = (model_t){.n = n, .p = p, .b = b, .c = c};
    if (csr("Model", "l", o[0], o[1], o[2], n, n + 1, &self->m.l, &self->l_mem) < 0
        || csr("Model", "m", o[3], o[4], o[5], n, p, &self->m.m, &self->m_mem) < 0) {
        Py_DECREF(self);
        return NULL;
    }
    return (PyObject *)self;
}

static PyTypeObject ModelType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "agrefine_sim._rk4.Model",
    .tp_basicsize = sizeof(Model),
    .tp_dealloc = (destructor)Model_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Model(*, l_indptr, l_indices, l_data, m_indptr, m_indices, m_data, inputs, b, c): the building "
              "model, checked and copied; see the C source's header.",
    .tp_new = Model_new,
};

typedef struct {
    PyObject_HEAD
    restricted_t m;
    void *l_mem, *pos_mem;
} Restricted;

static void Restricted_dealloc(Restricted *self)
{
    PyMem_Free(self->l_mem);
    PyMem_Free(self->pos_mem);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *Restricted_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{
    static char *kw[] = {"pos", "pos_others", "l_indptr", "l_indices", "l_data", "c", NULL};
    const char *fn = "Restricted";
    PyObject *o[6] = {NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "|$OOOOOO:Restricted", kw, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5])
        || given(fn, kw, o, 6) < 0)
        return NULL;
    double c = PyFloat_AsDouble(o[5]);
    if (c == -1.0 && PyErr_Occurred())
        return NULL;
    Py_buffer pos, pso;
    pso.obj = NULL;
    if (view(&pos, o[0], fn, "pos", 'q', 1, 0, 0) || view(&pso, o[1], fn, "pos_others", 'q', 1, 0, 0)) {
        PyBuffer_Release(&pos);
        return NULL;
    }
    Py_ssize_t d = pos.shape[0], nd = pso.shape[0], ndeps = d + nd;  /* two real int64 arrays: no overflow */
    size_t bytes;
    Restricted *self = (Restricted *)type->tp_alloc(type, 0);
    int64_t *both = self ? sized_malloc(&bytes, ndeps, 1, 0, sizeof(int64_t)) : NULL;
    char *seen = both ? PyMem_Calloc((size_t)ndeps + 1, 1) : NULL;
    if (seen == NULL) {
        if (self && !PyErr_Occurred())
            PyErr_NoMemory();
        PyMem_Free(both);
        goto fail;
    }
    self->pos_mem = both;
    for (Py_ssize_t k = 0; k < d; k++) both[k] = *(int64_t *)((char *)pos.buf + k * pos.strides[0]);
    for (Py_ssize_t k = 0; k < nd; k++) both[d + k] = *(int64_t *)((char *)pso.buf + k * pso.strides[0]);
    int twice = 0;
    for (Py_ssize_t k = 0; k < ndeps && !twice; k++) {  /* pos and pos_others: together each position once */
        twice = both[k] < 0 || both[k] >= ndeps || seen[both[k]];
        if (!twice)
            seen[both[k]] = 1;
    }
    PyMem_Free(seen);
    if (twice) {
        PyErr_SetString(PyExc_ValueError, "_rk4.Restricted: pos and pos_others are not a permutation of the deps");
        goto fail;
    }
    self->m = (restricted_t){.d = d, .o = nd, .pos = both, .pos_others = both + d, .c = c};
    if (csr(fn, "l", o[2], o[3], o[4], d, ndeps + 1, &self->m.l, &self->l_mem) < 0)
        goto fail;
    PyBuffer_Release(&pos), PyBuffer_Release(&pso);
    return (PyObject *)self;
fail:
    PyBuffer_Release(&pos), PyBuffer_Release(&pso);
    Py_XDECREF(self);
    return NULL;
}

static PyTypeObject RestrictedType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "agrefine_sim._rk4.Restricted",
    .tp_basicsize = sizeof(Restricted),
    .tp_dealloc = (destructor)Restricted_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Restricted(*, pos, pos_others, l_indptr, l_indices, l_data, c): the restricted building model, "
              "checked and copied; see the C source's header.",
    .tp_new = Restricted_new,
};

/* ---- flow, flow_dims ---- */

#define NARGS 8  /* the arrays of a call: x, u or others, w_term or cst, tu, tb or vent, out, lo, hi */

static void release(Py_buffer *v, int count)
{
    for (int i = 0; i < count; i++) PyBuffer_Release(&v[i]);
}

static PyObject *flow(PyObject *self, PyObject *args, PyObject *kwds)
{
    (void)self;
    static char *kw[] = {"model", "x", "u", "w_term", "tu", "tb", "h", "steps", "out", "lo", "hi", NULL};
    const char *fn = "flow";
    Model *model;
    PyObject *o[8];
    double h;
    long steps;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!OOOOOdlOOO:flow", kw, &ModelType, &model, &o[0], &o[1], &o[2],
                                     &o[3], &o[4], &h, &steps, &o[5], &o[6], &o[7]))
        return NULL;
    const model_t *m = &model->m;
    Py_buffer v[NARGS];
    for (int i = 0; i < NARGS; i++) v[i].obj = NULL;
    Py_buffer *x = &v[0], *u = &v[1], *wt = &v[2], *tu = &v[3], *tb = &v[4], *out = &v[5], *lo = &v[6], *hi = &v[7];
    PyObject *result = NULL;
    double *work = NULL;
    double least = INFINITY, greatest = -INFINITY;  /* what an empty batch returns */
    if (view(x, o[0], fn, "x", 'd', 2, 0, 1) < 0)
        goto done;
    Py_ssize_t rows = x->shape[0], n = m->n, p = m->p;
    size_t bytes;
    if (steps < 0) {
        PyErr_SetString(PyExc_ValueError, "_rk4.flow: steps: negative");
        goto done;
    }
    if (shaped(x, fn, "x", rows, n, 0) || view(u, o[1], fn, "u", 'd', 2, 0, 1) || shaped(u, fn, "u", rows, p, 0)
        || view(wt, o[2], fn, "w_term", 'd', 2, 0, 1) || shaped(wt, fn, "w_term", rows, n, 0)
        || column(tu, o[3], fn, "tu", rows) || column(tb, o[4], fn, "tb", rows)
        || view(out, o[5], fn, "out", 'd', 2, 1, 1) || shaped(out, fn, "out", rows, n, 0)
        || view(lo, o[6], fn, "lo", 'd', 2, 1, 1) || shaped(lo, fn, "lo", rows, n, 0)
        || view(hi, o[7], fn, "hi", 'd', 2, 1, 1) || shaped(hi, fn, "hi", rows, n, 0))
        goto done;
    if (rows == 0 || n == 0) {  /* nothing to integrate */
        result = Py_BuildValue("dd", least, greatest);
        goto done;
    }
    if ((work = sized_malloc(&bytes, n, 1, 0, 11 * LANES * sizeof(double))) == NULL)
        goto done;
    Py_BEGIN_ALLOW_THREADS
    integrate(m, rows, steps, h, x->buf, u->buf, wt->buf, tu->buf, tb->buf, out->buf, lo->buf, hi->buf, work, &least,
              &greatest);
    Py_END_ALLOW_THREADS
    result = Py_BuildValue("dd", least, greatest);
done:
    PyMem_Free(work);
    release(v, NARGS);
    return result;
}

static PyObject *flow_dims(PyObject *self, PyObject *args, PyObject *kwds)
{
    (void)self;
    static char *kw[] = {"model", "x", "others", "cst", "vent", "tu", "h", "steps", "out", "lo", "hi", NULL};
    const char *fn = "flow_dims";
    Restricted *model;
    PyObject *o[8];
    double h;
    long steps;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!OOOOOdlOOO:flow_dims", kw, &RestrictedType, &model, &o[0], &o[1],
                                     &o[2], &o[3], &o[4], &h, &steps, &o[5], &o[6], &o[7]))
        return NULL;
    const restricted_t *m = &model->m;
    Py_buffer v[NARGS];
    for (int i = 0; i < NARGS; i++) v[i].obj = NULL;
    Py_buffer *x = &v[0], *oth = &v[1], *cst = &v[2], *vent = &v[3], *tu = &v[4], *out = &v[5], *lo = &v[6],
              *hi = &v[7];
    PyObject *result = NULL;
    double *work = NULL;
    double least = INFINITY, greatest = -INFINITY;  /* what an empty batch returns */
    Py_ssize_t nodes, others_row;
    size_t bytes;
    if (steps < 0) {
        PyErr_SetString(PyExc_ValueError, "_rk4.flow_dims: steps: negative");
        return NULL;
    }
    if (__builtin_mul_overflow(steps, 2, &nodes) || __builtin_add_overflow(nodes, 1, &nodes)
        || __builtin_mul_overflow(nodes, m->o, &others_row)) {
        PyErr_SetString(PyExc_ValueError, "_rk4.flow_dims: steps: (2 steps + 1) nodes of the other states overflow");
        return NULL;
    }
    if (view(x, o[0], fn, "x", 'd', 2, 0, 1) < 0)
        goto done;
    Py_ssize_t rows = x->shape[0], d = m->d;
    if (shaped(x, fn, "x", rows, d, 0) || view(oth, o[1], fn, "others", 'd', 3, 0, 1)
        || shaped(oth, fn, "others", rows, nodes, m->o)
        || view(cst, o[2], fn, "cst", 'd', 2, 0, 1) || shaped(cst, fn, "cst", rows, d, 0)
        || view(vent, o[3], fn, "vent", 'd', 2, 0, 1) || shaped(vent, fn, "vent", rows, d, 0)
        || column(tu, o[4], fn, "tu", rows)
        || view(out, o[5], fn, "out", 'd', 2, 1, 1) || shaped(out, fn, "out", rows, d, 0)
        || view(lo, o[6], fn, "lo", 'd', 2, 1, 1) || shaped(lo, fn, "lo", rows, d, 0)
        || view(hi, o[7], fn, "hi", 'd', 2, 1, 1) || shaped(hi, fn, "hi", rows, d, 0))
        goto done;
    if (rows > 0 && d > 0) {  /* else nothing to integrate */
        if ((work = sized_malloc(&bytes, d, d + m->o + 1, 6, sizeof(double))) == NULL)  /* 6 |dims| + |deps| + 1 */
            goto done;
        Py_BEGIN_ALLOW_THREADS
        integrate_dims(m, rows, steps, h, x->buf, oth->buf, others_row, cst->buf, vent->buf, tu->buf, out->buf,
                       lo->buf, hi->buf, work, &least, &greatest);
        Py_END_ALLOW_THREADS
    }
    result = Py_BuildValue("dd", least, greatest);
done:
    PyMem_Free(work);
    release(v, NARGS);
    return result;
}

static PyMethodDef methods[] = {
    {"flow", (PyCFunction)(void (*)(void))flow, METH_VARARGS | METH_KEYWORDS,
     "flow(model, x, u, w_term, tu, tb, h, steps, out, lo, hi) -> (least of lo, greatest of hi): RK4 of the "
     "building model (a Model), see the C source's header."},
    {"flow_dims", (PyCFunction)(void (*)(void))flow_dims, METH_VARARGS | METH_KEYWORDS,
     "flow_dims(model, x, others, cst, vent, tu, h, steps, out, lo, hi) -> (least of lo, greatest of hi): RK4 of "
     "the restricted building model (a Restricted), see the C source's header."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, .m_name = "_rk4",
                                    .m_doc = "Compiled RK4 of the building model.", .m_size = -1,
                                    .m_methods = methods};

PyMODINIT_FUNC PyInit__rk4(void)
{
    if (PyType_Ready(&ModelType) < 0 || PyType_Ready(&RestrictedType) < 0)
        return NULL;
    PyObject *mod = PyModule_Create(&module);
    if (mod == NULL)
        return NULL;
    if (PyModule_AddObjectRef(mod, "Model", (PyObject *)&ModelType) < 0
        || PyModule_AddObjectRef(mod, "Restricted", (PyObject *)&RestrictedType) < 0) {
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
