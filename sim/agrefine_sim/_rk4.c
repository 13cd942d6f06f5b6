/* Compiled fixed-step RK4 of the building model over one sampling period (agrefine_sim.building).
 *
 * flow(x, u, w_term, tu, tb, l_indptr, l_indices, l_data, m_indptr, m_indices, m_data, b, c, h, steps,
 *      out, lo, hi)
 * integrates every row r of x (rows, n) under the right-hand side
 *
 *     g(x)_i = ((L x)_i + w_term_i) + ((M u)_i (x_i - tu)) b + c (tb - (x_i + 273.15)^4)
 *
 * with the conduction matrix L (n, n) and the ventilation mixing M (n, p) in CSR form (indptr int64
 * (n+1), indices int64 (nnz), data float64 (nnz); L may hold padding entries, column n, coefficient 0.0),
 * the row's input u (rows, p) and held disturbance terms w_term (rows, n), tu and tb (rows,), for
 * `steps` classical RK4 steps of h s.
 * It writes the end state to out (rows, n) and the componentwise min/max over the initial state and every
 * stage state to lo, hi (rows, n); NaN propagates into both. It returns (least, greatest): the least entry
 * of lo and the greatest of hi over every row (NaN if any is NaN; inf, -inf for no rows), so that a caller
 * can test a whole batch against a domain without reducing the arrays. Every buffer is C-contiguous float64
 * or int64, as described; the caller (building.py) checks shapes and dtypes.
 *
 * flow_dims(x, others, pos, pos_others, l_indptr, l_indices, l_data, cst, vent, tu, c, h, steps, out, lo, hi)
 * is the same (out, lo, hi; it returns None, no extent) for the restricted model of the rooms `dims`
 * (building.py's `restrict`), whose right-hand
 * side reads the states deps ⊇ dims:
 *
 *     g(xd)_i = (((L xd)_i + cst_i) + vent_i (x_i - tu)) - c (x_i + 273.15)^4,    x_i = xd[pos_i]
 *
 * with x (rows, |dims|) the integrated states at the positions pos (|dims|,) of xd (|deps|,), the other
 * states at pos_others (|deps| - |dims|,) read from others (rows, 2 steps + 1, |deps| - |dims|) at the
 * stage's half-step node (step s: 2s, 2s+1, 2s+1, 2s+2), L (|dims|, |deps|) in CSR form (padding: column
 * |deps|), cst, vent (rows, |dims|), tu (rows,).
 *
 * The floating-point operations are those of building.py's numpy `bind` and agrefine.systems.rk4, in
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

/* (x + 273.15)^4 as numpy's bind computes it: the sum squared, squared again. */
static inline double kelvin4(double x)
{
    double y = x + KELVIN;
    y *= y;
    return y * y;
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

/* out = g(x) for the lanes (the header's formula, each lane one row); vu: M u, wt: w_term (n lanes), tu, tb
 * (one lane each). */
static void rhs_lanes(const model_t *m, const double *restrict x, const double *restrict vu,
                      const double *restrict wt, const double *restrict tu, const double *restrict tb,
                      double *restrict out)
{
    product_lanes(&m->l, m->n, x, out);
    for (Py_ssize_t i = 0; i < m->n; i++)
        for (int g = 0; g < LANES; g++) {
            const Py_ssize_t j = i * LANES + g;
            double s = out[j];
            const double y = kelvin4(x[j]);
            s += wt[j];
            s += (vu[j] * (x[j] - tu[g])) * m->b;
            s += m->c * (tb[g] - y);
            out[j] = s;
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

/* The restricted model (flow_dims): rows in turn; work: 6 |dims| + |deps| + 1 doubles. */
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
    for (Py_ssize_t i = 0; i < m->d; i++) {
        double s = out[i];
        const double y = kelvin4(x[i]);
        s += cst[i];
        s += vent[i] * (x[i] - tu);
        s -= m->c * y;
        out[i] = s;
    }
}

static void integrate_dims(const restricted_t *m, Py_ssize_t rows, long steps, double h, const double *x0,
                           const double *others, const double *cst, const double *vent, const double *tu,
                           double *out, double *lo, double *hi, double *work)
{
    Py_ssize_t d = m->d, ndeps = m->d + m->o;
    double *x = work, *xs = x + d, *k1 = xs + d, *k2 = k1 + d, *k3 = k2 + d, *k4 = k3 + d, *xd = k4 + d;
    double h2 = h / 2, h6 = h / 6;
    xd[ndeps] = 0.0;  /* what L's padding entries read */
    for (Py_ssize_t r = 0; r < rows; r++) {
        const double *oth = others + r * (2 * steps + 1) * m->o, *cr = cst + r * d, *vr = vent + r * d;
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
        for (Py_ssize_t i = 0; i < d; i++)  /* NaN: as in integrate (each slope reads its own x_i) */
            if (x[i] != x[i]) l[i] = hh[i] = x[i];
        memcpy(out + r * d, x, d * sizeof(double));
    }
}

static int sized(Py_buffer *buf, Py_ssize_t count, const char *name)
{
    if (buf->len != count * 8) {
        PyErr_Format(PyExc_ValueError, "flow: %s has %zd bytes, expected %zd", name, buf->len, count * 8);
        return 0;
    }
    return 1;
}

/* A CSR matrix of `rows` rows and `cols` columns from its three buffers, checked. */
static int csr(Py_buffer *ip, Py_buffer *ix, Py_buffer *da, Py_ssize_t rows, Py_ssize_t cols, csr_t *a)
{
    Py_ssize_t nnz = da->len / 8;
    if (!(sized(ip, rows + 1, "indptr") && sized(ix, nnz, "indices") && sized(da, nnz, "data")))
        return 0;
    a->indptr = ip->buf, a->indices = ix->buf, a->data = da->buf;
    if (a->indptr[0] != 0 || a->indptr[rows] != nnz) {
        PyErr_SetString(PyExc_ValueError, "flow: indptr does not span the matrix");
        return 0;
    }
    a->width = rows ? a->indptr[1] : 0;
    for (Py_ssize_t i = 0; i < rows; i++) {
        if (a->indptr[i] > a->indptr[i + 1]) {
            PyErr_SetString(PyExc_ValueError, "flow: indptr decreases");
            return 0;
        }
        if (a->indptr[i + 1] - a->indptr[i] != a->width) a->width = 0;
    }
    for (Py_ssize_t k = 0; k < nnz; k++)
        if (a->indices[k] < 0 || a->indices[k] >= cols) {
            PyErr_SetString(PyExc_ValueError, "flow: column index out of range");
            return 0;
        }
    return 1;
}

/* The common end of both entry points: the work array freed, every argument buffer released. */
static PyObject *finish(PyObject *result, double *work, Py_buffer *const *all, size_t count)
{
    PyMem_RawFree(work);
    for (size_t i = 0; i < count; i++) PyBuffer_Release(all[i]);
    return result;
}

static PyObject *flow(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer x, u, wt, tu, tb, lp, li, ld, mp, mi, md, out, lo, hi;
    double b, c, h;
    long steps;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*y*y*y*y*y*dddlw*w*w*", &x, &u, &wt, &tu, &tb, &lp, &li, &ld, &mp, &mi,
                          &md, &b, &c, &h, &steps, &out, &lo, &hi))
        return NULL;
    Py_buffer *all[] = {&x, &u, &wt, &tu, &tb, &lp, &li, &ld, &mp, &mi, &md, &out, &lo, &hi};
    PyObject *result = NULL;
    double *work = NULL;
    model_t m = {.b = b, .c = c};
    double least = INFINITY, greatest = -INFINITY;  /* what an empty batch returns */
    Py_ssize_t rows = tu.len / 8;
    m.n = lp.len / 8 - 1;
    m.p = rows ? u.len / 8 / rows : 0;  /* checked below: u is (rows, p) */
    if (m.n < 0 || tu.len % 8 || steps < 0) {
        PyErr_SetString(PyExc_ValueError, "flow: bad indptr, tu or steps");
        goto done;
    }
    if (rows == 0) {  /* nothing to integrate (and no input width to check M against) */
        result = Py_BuildValue("dd", least, greatest);
        goto done;
    }
    if (!(sized(&x, rows * m.n, "x") && sized(&u, rows * m.p, "u") && sized(&wt, rows * m.n, "w_term")
          && sized(&tb, rows, "tb") && sized(&out, rows * m.n, "out") && sized(&lo, rows * m.n, "lo")
          && sized(&hi, rows * m.n, "hi") && csr(&lp, &li, &ld, m.n, m.n + 1, &m.l)
          && csr(&mp, &mi, &md, m.n, m.p, &m.m)))
        goto done;
    work = PyMem_RawMalloc(11 * (m.n + 1) * LANES * sizeof(double));
    if (work == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    integrate(&m, rows, steps, h, x.buf, u.buf, wt.buf, tu.buf, tb.buf, out.buf, lo.buf, hi.buf, work, &least,
              &greatest);
    Py_END_ALLOW_THREADS
    result = Py_BuildValue("dd", least, greatest);
done:
    return finish(result, work, all, sizeof all / sizeof all[0]);
}

static PyObject *flow_dims(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer x, oth, pos, pso, lp, li, ld, cst, vent, tu, out, lo, hi;
    double c, h;
    long steps;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*y*y*y*y*ddlw*w*w*", &x, &oth, &pos, &pso, &lp, &li, &ld, &cst, &vent,
                          &tu, &c, &h, &steps, &out, &lo, &hi))
        return NULL;
    Py_buffer *all[] = {&x, &oth, &pos, &pso, &lp, &li, &ld, &cst, &vent, &tu, &out, &lo, &hi};
    PyObject *result = NULL;
    double *work = NULL;
    restricted_t m = {.d = pos.len / 8, .o = pso.len / 8, .pos = pos.buf, .pos_others = pso.buf, .c = c};
    Py_ssize_t rows = tu.len / 8, ndeps = m.d + m.o;
    if (tu.len % 8 || pos.len % 8 || pso.len % 8 || steps < 0) {
        PyErr_SetString(PyExc_ValueError, "flow_dims: bad tu, pos, pos_others or steps");
        goto done;
    }
    if (!(sized(&x, rows * m.d, "x") && sized(&oth, rows * (2 * steps + 1) * m.o, "others")
          && sized(&cst, rows * m.d, "cst") && sized(&vent, rows * m.d, "vent") && sized(&out, rows * m.d, "out")
          && sized(&lo, rows * m.d, "lo") && sized(&hi, rows * m.d, "hi")
          && csr(&lp, &li, &ld, m.d, ndeps + 1, &m.l)))
        goto done;
    for (Py_ssize_t k = 0; k < ndeps; k++) {  /* pos and pos_others: together each position once */
        const int64_t v = k < m.d ? m.pos[k] : m.pos_others[k - m.d];
        int twice = 0;
        for (Py_ssize_t j = 0; j < k; j++) twice |= v == (j < m.d ? m.pos[j] : m.pos_others[j - m.d]);
        if (v < 0 || v >= ndeps || twice) {
            PyErr_SetString(PyExc_ValueError, "flow_dims: pos and pos_others are not a permutation of the deps");
            goto done;
        }
    }
    work = PyMem_RawMalloc((6 * m.d + ndeps + 1) * sizeof(double));
    if (work == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    integrate_dims(&m, rows, steps, h, x.buf, oth.buf, cst.buf, vent.buf, tu.buf, out.buf, lo.buf, hi.buf, work);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    return finish(result, work, all, sizeof all / sizeof all[0]);
}

static PyMethodDef methods[] = {
    {"flow", flow, METH_VARARGS,
     "flow(x, u, w_term, tu, tb, l_indptr, l_indices, l_data, m_indptr, m_indices, m_data, b, c, h, steps, "
     "out, lo, hi) -> (least of lo, greatest of hi): RK4 of the building model, see the C source's header."},
    {"flow_dims", flow_dims, METH_VARARGS,
     "flow_dims(x, others, pos, pos_others, l_indptr, l_indices, l_data, cst, vent, tu, c, h, steps, out, lo, "
     "hi): RK4 of the restricted building model, see the C source's header."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, .m_name = "_rk4",
                                    .m_doc = "Compiled RK4 of the building model.", .m_size = -1,
                                    .m_methods = methods};

PyMODINIT_FUNC PyInit__rk4(void) { return PyModule_Create(&module); }
